"""Property-based fuzzing (hypothesis) of the four ways hostile input reaches robohm: NACHI program
lines, probe CSVs, meshes and job.toml values.

Invariants, every case: the outcome is a result or a RobohmError with the exit code of its kind
(0, 2, 3, 4, 5), never another exception (a traceback) and never longer than BOUND_S (a hang);
the verifier never PASSES a program that an independent line-by-line oracle (written here, not
imported) finds wrong; a run changes nothing outside its out/, and out/ is either the old one
or a new, complete one. The counts are printed at the end of the session (tests/conftest.py).
`make fuzz` (ROBOHM_FUZZ_SCALE=20) runs twenty times as many, drawn afresh each time.
"""

import json
import math
import os
import re
import signal
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.cache import file_digest
from pipeline.job import SCHEMA
from pipeline.run import MANIFEST, run_job
from postproc.nachi_parse import _scan_fast, _scan_lines, scan_moves
from postproc.verify import PASSED, verify
from robot.exceptions import RobohmError
from robot.kinematics import ik
from robot.model import load_robot
from robot.poses import pose_matrix
from slicing.parts import load_model
from vision.surface_files import load_surface

ROOT = Path(__file__).resolve().parents[1]
OK_PROGRAM = ROOT / "tests" / "data" / "bad" / "programs" / "ok" / "SC300F-01-A.001"
BOUND_S = 60.0
STATS: dict[str, Counter] = {}
VERDICTS: Counter = Counter()  # of the fuzzed NACHI programs
CODES = {0, 2, 3, 4, 5}

# make test: a fixed, repeatable set of cases (about a minute); make fuzz: ROBOHM_FUZZ_SCALE=20, random
SCALE = float(os.environ.get("ROBOHM_FUZZ_SCALE", "1"))
settings.register_profile(
    "robohm",
    deadline=None,
    derandomize=SCALE == 1,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
settings.load_profile("robohm")


def examples(n: int) -> settings:
    return settings(max_examples=max(1, int(n * SCALE)))


NACHI = load_robot("nachi_sc300f02")


class Hang(BaseException):
    """Raised by SIGALRM when a case runs past BOUND_S (a BaseException: no `except Exception` hides it)."""


@contextmanager
def bounded(seconds: float = BOUND_S):
    def alarm(signum, frame):
        raise Hang()

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def record(kind: str, work):
    """Run one case; count its outcome. Returns (outcome, value): ok / clear error / traceback / hang."""
    stats = STATS.setdefault(kind, Counter())
    stats["cases"] += 1
    try:
        with bounded():
            value = work()
    except RobohmError as exc:
        stats["clear errors"] += 1
        assert exc.exit_code in CODES
        return "error", exc
    except Hang:
        stats["hangs"] += 1
        raise AssertionError(f"{kind}: a case ran past {BOUND_S:g} s") from None
    except Exception as exc:
        stats["tracebacks"] += 1
        raise AssertionError(f"{kind}: {type(exc).__name__}: {exc}") from exc
    stats["ok"] += 1
    return "ok", value


# ---- NACHI program lines ------------------------------------------------------------------------

OK_TEXT = OK_PROGRAM.read_bytes().decode("ascii")
OK_LINES = OK_TEXT.split("\r\n")[:-1]
JUNK = st.text(
    alphabet=st.sampled_from(list("0123456789.,-+()=ASMHRLPCOXJWIE eEnaifNA'\"\r\n\tMOVEXSETDLY")), max_size=12
)
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**6), 10**6).map(str),
    st.sampled_from(["1e308", "-0", ".5", "5.", "00", ""]),
)


@st.composite
def mutated_programs(draw) -> str:
    lines = list(OK_LINES)
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        op = draw(
            st.sampled_from(
                [
                    "replace-char",
                    "insert",
                    "delete-span",
                    "number",
                    "drop-line",
                    "duplicate",
                    "lowercase",
                    "new-line",
                    "swap",
                ]
            )
        )
        line = lines[k]
        if op == "replace-char" and line:
            i = draw(st.integers(0, len(line) - 1))
            lines[k] = line[:i] + draw(JUNK.filter(bool))[0] + line[i + 1 :]
        elif op == "insert":
            i = draw(st.integers(0, len(line)))
            lines[k] = line[:i] + draw(JUNK) + line[i:]
        elif op == "delete-span" and line:
            i = draw(st.integers(0, len(line) - 1))
            lines[k] = line[:i] + line[i + draw(st.integers(1, 8)) :]
        elif op == "number":
            nums = list(re.finditer(r"-?\d+(?:\.\d+)?", line))
            if nums:
                m = nums[draw(st.integers(0, len(nums) - 1))]
                lines[k] = line[: m.start()] + draw(NUMBERS) + line[m.end() :]
        elif op == "drop-line":
            del lines[k]
        elif op == "duplicate":
            lines.insert(k, line)
        elif op == "lowercase":
            lines[k] = line.lower()
        elif op == "new-line":
            lines.insert(
                k,
                draw(
                    st.sampled_from(
                        [
                            "IF V1%=1",
                            "GOTO *A",
                            "*A",
                            "CALLP 1",
                            "CALLP 7",
                            "SETM O0,1",
                            "WAITI I3",
                            "DELAY -1",
                            'REM "x"',
                            "' comment",
                            "",
                            "END",
                            "P1 = (1,2,3,4,5,6)",
                            "SET O5",
                            "RESET O99999",
                        ]
                    )
                ),
            )
        elif op == "swap" and len(lines) > 1:
            j = draw(st.integers(0, len(lines) - 1))
            lines[k], lines[j] = lines[j], lines[k]
        if not lines:
            lines = ["END"]
    ending = draw(st.sampled_from(["\r\n", "\n", "\r"]))
    return ending.join(lines) + draw(st.sampled_from([ending, ""]))


_DEC = r"-?(?:\d+(?:\.\d*)?|\.\d+)"


def oracle_problem(text: str) -> str | None:
    """An independent reading of what PASSED promises: None if every line is a known, in-range
    instruction and every Cartesian target reachable, else the first reason."""
    if "\r" in text.replace("\r\n", ""):
        return "bare CR"
    lines = [ln.rstrip("\r") for ln in text.split("\n")]
    if lines and lines[-1] == "":
        lines.pop()
    code = [re.sub(r"[ \t]+'.*$", "", ln).strip() for ln in lines]  # trailing comments: after a blank
    code = [ln for ln in code if ln and not ln.startswith("'") and not re.fullmatch(r"REM(\s.*)?", ln)]
    if not code or code[-1] != "END" or code.count("END") != 1:
        return "END"
    moves = 0
    for ln in code[:-1]:
        if ln.startswith("MOVEX "):
            fields = ln[6:].split(",(")
            if len(fields) != 2:
                return f"shape: {ln}"
            head, rest = fields
            values, _, tail = rest.partition("),")
            h = head.split(",")
            if (
                len(h) != 5
                or not re.fullmatch(r"A=[1-8]P?", h[0])
                or h[1] not in ("AC=0", "AC=1", "AC=2", "AC=3")
                or h[2] not in ("SM=0", "SM=1", "SM=2", "SM=3")
                or h[3] not in ("M1X", "M1J")
                or h[4] not in ("P", "L", "C1", "C2")
            ):
                return f"head: {ln}"
            v = values.split(",")
            if len(v) != 6 or not all(re.fullmatch(_DEC, x) for x in v):
                return f"values: {ln}"
            t = tail.split(",")
            if len(t) < 3 or not re.fullmatch(rf"[SR]={_DEC}", t[0]) or t[1] != "H=1" or t[2] != "MS":
                return f"tail: {ln}"
            sp = float(t[0][2:])
            if not (0 < sp <= (100 if t[0][0] == "R" else 2000)):
                return f"speed: {ln}"
            q = np.array([float(x) for x in v])
            if h[3] == "M1X":
                if not ik(NACHI, pose_matrix(q), limits=True)[1].any():
                    return f"unreachable: {ln}"
            elif np.any(q < NACHI.joint_limits[:, 0]) or np.any(q > NACHI.joint_limits[:, 1]):
                return f"joint limits: {ln}"
            moves += 1
        elif m := (
            re.fullmatch(r"SETM O(\d+),([01])", ln)
            or re.fullmatch(r"(?:SET|RESET) O(\d+)", ln)
            or re.fullmatch(r"WAIT[IJ] I(\d+)", ln)
        ):
            if not 1 <= int(m.group(1)) <= 2048:
                return f"port: {ln}"
        elif m := re.fullmatch(rf"DELAY ({_DEC})", ln):
            if not 0 <= float(m.group(1)) <= 600:
                return f"delay: {ln}"
        else:
            return f"unknown: {ln}"
    return None if moves else "no motion"


FIELDS = (
    "values",
    "frame",
    "interp",
    "speed",
    "pct",
    "tool",
    "variable",
    "call_before",
    "call_target",
    "accuracy",
    "accel_level",
)


@examples(300)
@given(mutated_programs())
def test_fuzz_nachi_programs(text):
    # the whole-text fast reading, where it answers, gives the line-by-line reading's table
    fast, slow = _scan_fast(text, "p"), _scan_lines(text, "p")
    if fast is not None:
        assert not slow.problems and not slow.unverified, slow.problems + slow.unverified
        for f in FIELDS:
            assert np.array_equal(getattr(fast, f), getattr(slow, f), equal_nan=True), f
        # the fast table finds each line without the text; the line-by-line one searches the text for it
        assert fast.text == ""
        assert [fast.line_step(k) for k in range(len(slow.values))] == [
            slow.line_step(k) for k in range(len(slow.values))
        ]
        calls = range(len(slow.call_target))
        assert [fast.call_line_step(j) for j in calls] == [slow.call_line_step(j) for j in calls]
    outcome, report = record("NACHI programs", lambda: verify([scan_moves(text, "SC300F-01-A.001")], NACHI))
    if outcome == "ok":
        assert report.exit_code in CODES
        VERDICTS[report.verdict] += 1
        if report.verdict == PASSED:
            why = oracle_problem(text)
            if why is not None:
                STATS["NACHI programs"]["false PASS"] += 1
            assert why is None, f"PASSED a program the oracle refuses ({why})"


def test_fuzz_the_unmutated_program_passes():
    assert oracle_problem(OK_TEXT) is None
    assert verify([scan_moves(OK_TEXT, "SC300F-01-A.001")], NACHI).verdict == PASSED


# ---- probe CSVs ---------------------------------------------------------------------------------


@st.composite
def probe_files(draw) -> tuple[bytes, bool]:
    """A probe grid over a smooth board (z 740 +- 15 mm) as CSV text, perhaps damaged; and whether
    one z was moved by more than 50 mm (which must then be refused)."""
    nx, ny = draw(st.integers(4, 7)), draw(st.integers(4, 7))
    xs, ys = np.linspace(-400, 400, nx), np.linspace(-1900, -1500, ny)
    rows = [[x, y, 740 + 10 * math.sin(x / 500) + 5 * math.cos((y + 1700) / 300)] for x in xs for y in ys]
    moved = False
    mutation = draw(
        st.sampled_from(["none", "z", "cut", "text", "short", "extra", "duplicate", "nan", "header", "bytes"])
    )
    k = draw(st.integers(0, len(rows) - 1))
    body = [f"{x:g},{y:g},{z:.3f}" for x, y, z in rows]
    if mutation == "z":
        dz = draw(st.floats(-1e4, 1e4))
        body[k] = f"{rows[k][0]:g},{rows[k][1]:g},{rows[k][2] + dz:.3f}"
        moved = abs(dz) > 50
    elif mutation == "cut":
        body[k] = body[k][: draw(st.integers(0, len(body[k])))]
    elif mutation == "text":
        body[k] = body[k].replace(",", draw(st.sampled_from([";", " ", ",,", ",x,"])), 1)
    elif mutation == "short":
        body = body[: draw(st.integers(0, len(body)))]
    elif mutation == "extra":
        body.insert(k, draw(st.text(max_size=20)).replace("\x00", ""))
    elif mutation == "duplicate":
        body.insert(k, body[k])
    elif mutation == "nan":
        body[k] = body[k].rsplit(",", 1)[0] + "," + draw(st.sampled_from(["nan", "inf", "-inf", "1e308"]))
    elif mutation == "header":
        body.insert(0, "x_mm,y_mm,z_mm")
    raw = (
        ("\n".join(body) + "\n").encode("utf-8", "surrogatepass")
        if mutation != "bytes"
        else bytes(draw(st.lists(st.integers(0, 255), max_size=200)))
    )
    return raw, moved


@examples(120)
@given(probe_files())
def test_fuzz_probe_csvs(tmp_path_factory, case):
    raw, moved = case
    path = tmp_path_factory.mktemp("probe") / "probe.csv"
    path.write_bytes(raw)
    outcome, surface = record("probe CSVs", lambda: load_surface(path))
    if moved:
        assert outcome == "error", "a probe value moved by more than 50 mm was accepted"
    if outcome == "ok":
        x0, x1, y0, y1 = surface.domain
        assert np.all(np.isfinite(surface.height(np.array([x0, x1]), np.array([y0, y1]))))


# ---- meshes -------------------------------------------------------------------------------------


@st.composite
def mesh_files(draw) -> tuple[str, bytes]:
    base = trimesh.creation.box((draw(st.floats(0.5, 500)),) * 3)
    v = np.array(base.vertices)
    f = np.array(base.faces)
    mutation = draw(st.sampled_from(["none", "vertex", "drop-face", "index", "scale", "flip"]))
    if mutation == "vertex":
        v[draw(st.integers(0, len(v) - 1)), draw(st.integers(0, 2))] = draw(
            st.floats(allow_nan=True, allow_infinity=True)
        )
    elif mutation == "drop-face":
        f = np.delete(f, draw(st.integers(0, len(f) - 1)), axis=0)
    elif mutation == "index":
        f[draw(st.integers(0, len(f) - 1)), 0] = draw(st.integers(-20, 20))
    elif mutation == "scale":
        v *= draw(st.sampled_from([1e-9, 1e3, 1e9]))
    elif mutation == "flip":
        f = f[:, ::-1]
    kind = draw(st.sampled_from(["stl", "obj"]))
    if kind == "obj":
        lines = [f"v {a!r} {b!r} {c!r}" for a, b, c in v.tolist()] + [
            f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f.tolist()
        ]
        return kind, ("\n".join(lines) + "\n").encode("ascii")
    valid = (f >= 0).all() and (f < len(v)).all()
    tri = v[np.clip(f, 0, len(v) - 1)] if valid else v[np.abs(f) % len(v)]
    return kind, trimesh.exchange.stl.export_stl(
        trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3), process=False)
    )


@examples(100)
@given(mesh_files())
def test_fuzz_meshes(tmp_path_factory, case):
    kind, raw = case
    path = tmp_path_factory.mktemp("mesh") / f"part.{kind}"
    path.write_bytes(raw)
    outcome, mesh = record("meshes", lambda: load_model(path))
    if outcome == "ok":
        assert np.all(np.isfinite(mesh.vertices)) and mesh.is_watertight and mesh.volume > 0


# ---- job.toml values ----------------------------------------------------------------------------

TINY = {
    "job": {"name": "tiny"},
    "model": {"block_mm": [10, 10, 1]},
    "process": {"layer_height_mm": 0.5, "track_width_mm": 2.0, "tool": "laser"},
    "placement": {"transform": [0, -1600, 735, 0, 0, 0]},
    "limits": {"max_layers": 400, "max_path_points": 100000, "max_placement_evaluations": 2000000},
}
# [limits] stays at the tiny job's values: raising them lets a case legitimately run for minutes
KEYS = [(s, k) for s, keys in SCHEMA.items() if s != "limits" for k in keys]


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, (int,)):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


VALUES = st.recursive(
    st.one_of(
        st.booleans(),
        st.integers(-(10**12), 10**12),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=30),
        st.sampled_from(["../x", "/etc/passwd", "probe.csv", "nachi_sc300f02", "a\nb", "dejavu-sans", "job.toml", ""]),
    ),
    lambda inner: st.lists(inner, max_size=7) | st.dictionaries(st.text(min_size=1, max_size=5), inner, max_size=2),
    max_leaves=8,
)


def write_job(folder: Path, values: dict) -> None:
    lines = []
    for section, keys in values.items():
        lines.append(f"[{section}]")
        lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in keys.items()]
    (folder / "job.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")


def out_state(out: Path):
    """The bytes of out/ and whether it is complete (every file its manifest lists, with its digest)."""
    files = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    manifest = json.loads(files[MANIFEST])["files"]
    complete = all(n in files and file_digest(out / n) == h for n, h in manifest.items())
    return files, complete


@pytest.fixture(scope="module")
def fuzz_job(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzzjob") / "tiny"
    folder.mkdir()
    write_job(folder, TINY)
    assert run_job(folder).code == 0
    return folder


@st.composite
def plausible(draw, section: str, key: str):
    """A value of the key's own type and range (so that some fuzzed jobs run to the end)."""
    k = SCHEMA[section][key]
    if k.kind == "bool":
        return draw(st.booleans())
    if k.kind == "choice":
        return draw(st.sampled_from(k.choices))
    lo = k.lo if k.lo is not None else (1e-3 if k.positive else 0.0)
    hi = k.hi if k.hi is not None else lo + 1000.0
    num = st.integers(int(math.ceil(lo)), int(hi)) if k.kind == "int" else st.floats(lo, hi)
    if k.kind == "floats":
        return draw(st.lists(st.floats(lo, hi), min_size=k.length or 1, max_size=k.length or 4))
    return draw(num) if k.kind in ("int", "float") else draw(VALUES)


@st.composite
def job_changes(draw):
    changes = []
    for _ in range(draw(st.integers(1, 3))):
        section, key = draw(st.sampled_from(KEYS))
        hostile = draw(st.booleans())
        changes.append(((section, key), draw(VALUES) if hostile else draw(plausible(section, key))))
    return changes


@examples(20)
@given(job_changes())
def test_fuzz_job_values(fuzz_job, changes):
    values = json.loads(json.dumps(TINY))
    for (section, key), v in changes:
        if section == "placement" and key != "transform":
            values["placement"].pop("transform", None)  # the search runs only without a fixed transform
        values.setdefault(section, {})[key] = v
    write_job(fuzz_job, values)
    outside = {
        p: p.read_bytes()
        for p in fuzz_job.parent.rglob("*")
        if p.is_file() and not {"out", "out.failed", ".robohm-cache"} & set(p.parts)  # the run's own outputs
    }
    before, _ = out_state(fuzz_job / "out")
    start = time.monotonic()
    outcome, result = record("job.toml values", lambda: run_job(fuzz_job))
    assert time.monotonic() - start < BOUND_S
    if outcome == "ok":
        assert result.code in CODES, result.message
        assert "Traceback" not in result.message
        if result.code:
            STATS["job.toml values"]["clear errors"] += 1
            STATS["job.toml values"]["ok"] -= 1
    after, complete = out_state(fuzz_job / "out")
    assert after == before or complete, "out/ is neither the old one nor a complete new one"
    assert {p: p.read_bytes() for p in outside} == outside, "a file outside out/ changed"
    assert not [p for p in fuzz_job.iterdir() if "robohm-tmp" in p.name or "robohm-old" in p.name]
