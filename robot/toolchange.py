"""How a cell's programs change tools (robot/cells/*.toml [tool_change]): the mode, the operator's
confirm input, the cell's tool-change program, and the home pose in joint degrees."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ToolChange:
    """How the programs change tools: "pause" (a joint move to home_deg, then wait for the operator's
    confirm input) or "callp" (a joint move to home_deg, then CALLP the cell's tool-change program,
    which must return to home_deg)."""

    mode: str = "pause"
    confirm_input: int = 20
    program: int | None = None
    home_deg: tuple[float, ...] = (0.0, 90.0, 0.0, 0.0, -90.0, 0.0)
    seconds: float = 120.0  # one change's time in the cycle time (s): the operator's pace, a provisional figure
