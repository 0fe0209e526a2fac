"""FD instructions robohm reads but does not simulate: a program that uses one is NOT VERIFIED, never
FAILED for it (only text that is not FD syntax is a problem) and never PASSED.

Each entry says what the instruction does and where robohm has seen it:
- "MZ04-01-A.003", "MZ07-01-A.100": programs saved by real FD controllers (tests/data/nachi-examples,
  their public sources in SOURCES.md);
- "format notes": the FD facts robohm's writer and reader were built from (gathered from real
  controller files, RoboDK's public NACHI post-processor and an FD translator; docs/nachi-programs.md);
- "third-party program": an FD program a user brought (issue 31: FORKMCR 71,26 starts a multitask
  program);
- "earlier list": names robohm listed before this table, with no file at hand that shows them. They
  are kept because NOT VERIFIED is the safe side: an unknown word is FAILED instead.
"""

from __future__ import annotations

_REAL_1, _REAL_2 = "MZ04-01-A.003", "MZ07-01-A.100"
_NOTES, _THIRD, _EARLIER = "format notes", "third-party program", "earlier list"

#: Mnemonic -> (what it does, where it was seen).
FD_UNSIMULATED: dict[str, tuple[str, str]] = {
    # program flow
    "IF": ("a condition (program flow)", _REAL_2),
    "ELSEIF": ("a condition (program flow)", _REAL_2),
    "ELSE": ("a condition (program flow)", _NOTES),
    "ENDIF": ("a condition (program flow)", _REAL_2),
    "SWITCH": ("a branch on a value (program flow)", _REAL_1),
    "CASE": ("a branch on a value (program flow)", _REAL_1),
    "BREAK": ("a branch on a value (program flow)", _REAL_1),
    "ENDS": ("a branch on a value (program flow)", _REAL_1),
    "DEFAULT": ("a branch on a value (program flow)", _EARLIER),
    "GOTO": ("a jump to a label (program flow)", _NOTES),
    "GOSUB": ("a subroutine call (program flow)", _EARLIER),
    "RET": ("a subroutine return (program flow)", _EARLIER),
    "RETURN": ("a subroutine return (program flow)", _EARLIER),
    "FOR": ("a loop (program flow)", _EARLIER),
    "NEXT": ("a loop (program flow)", _EARLIER),
    "WHILE": ("a loop (program flow)", _EARLIER),
    "ENDW": ("a loop (program flow)", _EARLIER),
    "STOP": ("a stop of the program", _EARLIER),
    "PAUSE": ("a pause of the program", _EARLIER),
    "HALT": ("a halt of the program", _EARLIER),
    "CALLJ": ("a call of a program by a variable", _EARLIER),
    "ONCALL": ("a call on an input (program flow)", _EARLIER),
    # variables
    "LETVI": ("an integer variable set (variables)", _REAL_2),
    "LETR": ("a pose variable set (variables)", _REAL_1),
    "LETVR": ("a real variable set (variables)", _EARLIER),
    "LETVF": ("a variable set (variables)", _EARLIER),
    "LETVS": ("a string variable set (variables)", _EARLIER),
    "LETP": ("a pose variable set (variables)", _EARLIER),
    # shifts, conveyor tracking, sensing: they move the taught path by what the controller measures
    "SHIFTR": ("a shift of the taught poses", _REAL_1),
    "SHIFTA": ("a shift of the taught poses", _EARLIER),
    "CNVI": ("conveyor tracking", _REAL_1),
    "CNVSFTSYNC": ("conveyor tracking", _REAL_1),
    "CNVSYNCI": ("conveyor tracking", _REAL_1),
    "GETFORCE": ("a force sensor reading", _REAL_2),
    # inputs, timers, waits on conditions
    "INH": ("an input held into a variable (I/O)", _REAL_1),
    "WAIT": ("a wait on a condition (I/O)", _EARLIER),
    "TIMER": ("a timer", _EARLIER),
    # multitask
    "FORKMCR": ("a multitask program started beside this one", _THIRD),
    # motion robohm does not write (it writes MOVEX only)
    "MOVEJ": ("a move of another form than MOVEX", _EARLIER),
    "MOVEL": ("a move of another form than MOVEX", _EARLIER),
}


def unsimulated(word: str) -> str | None:
    """What an FD instruction robohm does not simulate does (FD_UNSIMULATED), or None for another word."""
    entry = FD_UNSIMULATED.get(word.upper())
    return entry[0] if entry else None
