"""Shared fixtures: the robots of the kinematics tests, given as DH rows; copies of the sample jobs;
the fuzz counts in the summary."""

import fcntl
import os
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from gcodeparser import parse_gcode_lines

from pipeline.cli import main
from pipeline.run import run_job
from robot.model import load_robot, robot_from_dh

ALPHA = [90, 0, 90, -90, 90, 0]
SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def shuffled_groups(lengths, rnd) -> list[list[int]]:
    """The ids 0..sum(lengths)-1 shuffled by `rnd` and cut into groups of the given lengths."""
    ids = list(range(sum(lengths)))
    rnd.shuffle(ids)
    starts = np.cumsum([0] + list(lengths))
    return [ids[a:b] for a, b in zip(starts[:-1], starts[1:])]


#: A job that runs in a second or two: a 10 x 10 x 1 mm block, two layers, laser-deposited at a fixed place.
TINY = """[job]
name = "tiny"
[model]
block_mm = [10, 10, 1]
[process]
layer_height_mm = 0.5
track_width_mm = 2.0
tool = "laser"
[placement]
transform = [0, -1600, 735, 0, 0, 0]
"""


def tiny_job(folder: Path) -> Path:
    """A job folder holding the TINY job."""
    folder.mkdir(parents=True)
    (folder / "job.toml").write_text(TINY)
    return folder


def copy_sample(name, tmp_path):
    """A copy of samples/NAME under tmp_path, without its outputs and cache."""
    dst = tmp_path / name
    shutil.copytree(SAMPLES / name, dst, ignore=shutil.ignore_patterns("out", "out.failed", ".robohm-cache"))
    return dst


@pytest.fixture(scope="session")
def sample_run(tmp_path_factory):
    """sample_run(NAME): a copy of samples/NAME after one `run_job`, made once per test run (the
    pytest-xdist workers share it: the first to ask runs it under a lock, the others wait and read)
    and shared by every test that reads its out/: read it, never change it (copy it with ran_copy first)."""
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base  # the run's root, not a worker's
    root = shared / "sample-runs"
    root.mkdir(exist_ok=True)

    def get(name):
        job = root / name
        with open(root / f"{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            done = root / f"{name}.done"
            if not done.exists():
                shutil.rmtree(job, ignore_errors=True)
                copy_sample(name, root)
                result = run_job(job)
                assert result.code == 0, result.message
                done.write_text("ran\n")
        return job

    return get


#: A progress line of `robohm run` off a terminal (one a stage: its time, or "from the cache").
PROGRESS_LINE = re.compile(r"^robohm: .+: (?:(?:\(?\d+ of \d+\)?:? ?,? ?)?\d+\.\d s|from the cache)$")


def without_progress(err: str) -> str:
    """stderr without robohm run's progress lines (tests/test_startup.py checks those)."""
    return "".join(ln for ln in err.splitlines(keepends=True) if not PROGRESS_LINE.match(ln.rstrip("\n")))


def cli(capsys, *args) -> tuple[int, str, str]:
    """Run robohm in-process (the parsed command line, as the console script runs it after its imports):
    (exit code, stdout, stderr without the progress lines of a run)."""
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:  # argparse: a usage error (2), --help (0)
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, without_progress(out.err)


@pytest.fixture
def robohm(capsys):
    """robohm(*ARGS): the command run in-process, as a subprocess.CompletedProcess (returncode, stdout, stderr)."""

    def call(*args):
        code, out, err = cli(capsys, *args)
        return subprocess.CompletedProcess(["robohm", *map(str, args)], code, out, err)

    return call


def ran_copy(folder, tmp_path):
    """A copy of a job folder that has run (a sample_run): its inputs, out/ and cache, to change freely."""
    dst = tmp_path / folder.name
    shutil.copytree(folder, dst, symlinks=True)
    return dst


def abb_irb2400():
    return robot_from_dh("ABB IRB2400", [615, 0, 0, 755, 0, 85], [100, 705, 135, 0, 0, 0], ALPHA)


def kuka_kr6_r700():
    return robot_from_dh("KUKA KR6 R700", [400, 0, 0, 365, 0, 80], [25, 315, 35, 0, 0, 0], ALPHA)


@pytest.fixture(scope="session")
def nachi():
    return load_robot("nachi_sc300f02")


@pytest.fixture(params=["nachi", "abb", "kuka"], scope="session")
def any_robot(request):
    if request.param == "nachi":
        return load_robot("nachi_sc300f02")
    return abb_irb2400() if request.param == "abb" else kuka_kr6_r700()


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def pytest_terminal_summary(terminalreporter):
    """The fuzz suite's counts (tests/test_fuzz.py), when it ran."""
    fuzz = sys.modules.get("test_fuzz")
    if fuzz is None or not fuzz.STATS:
        return
    terminalreporter.section("fuzz cases")
    total = Counter()
    for kind, c in sorted(fuzz.STATS.items()):
        total.update(c)
        terminalreporter.write_line(f"{kind}: {_counts(c)}")
    terminalreporter.write_line(f"all: {_counts(total)}")
    terminalreporter.write_line(
        "verdicts of the fuzzed NACHI programs: " + ", ".join(f"{v} {n}" for v, n in sorted(fuzz.VERDICTS.items()))
    )


def _counts(c) -> str:
    return (
        f"{c['cases']} cases, {c['ok']} accepted, {c['clear errors']} clear errors, {c['tracebacks']} tracebacks, "
        f"{c['hangs']} hangs, {c['false PASS']} false PASS"
    )


def replay_screw(text: str, flow_of_rpm) -> list[tuple[np.ndarray, np.ndarray]]:
    """The screw commands of an extruder G-code, per deposit segment (from its M226 ... S1 wait): the step
    start times (s, from that edge; the last entry the end) and the commanded flows (mm^3/s) of M3 S (+),
    M4 S (-), M5 (0) and, in volumetric mode, G1 E F (E over its F), each held for its G4 P (ms): an
    independent reading of what the file tells the extruder to do (flow_of_rpm: the screw model)."""
    out, times, flows, now, cmd = [], None, None, 0.0, 0.0
    for ln in parse_gcode_lines(text):
        c, p = ln.command, ln.params
        if c == ("M", 226) and p.get("S") == 1:
            if times is not None:
                out.append((np.array(times + [now]), np.array(flows)))
            times, flows, now, cmd = [], [], 0.0, 0.0
        elif times is None:
            continue
        elif c == ("M", 3):
            cmd = float(flow_of_rpm(p["S"]))
        elif c == ("M", 4):
            cmd = -float(flow_of_rpm(p["S"]))
        elif c == ("M", 5):
            cmd = 0.0
        elif c == ("G", 4):
            times.append(now)
            flows.append(cmd)
            now += p["P"] / 1000.0
        elif c == ("G", 1) and "E" in p:  # E mm^3 at F mm^3/min: |E| / F of the time, its sign the direction
            times.append(now)
            flows.append(np.sign(p["E"]) * p["F"] / 60.0)
            now += abs(p["E"]) / (p["F"] / 60.0)
    if times is not None:
        out.append((np.array(times + [now]), np.array(flows)))
    return out


def lagged_delivery(times: np.ndarray, flows: np.ndarray, tau: float) -> np.ndarray:
    """Cumulative melt (mm^3) at each step boundary that a first-order lag tau dq/dt + q = u delivers for
    piecewise-constant commands from rest: over a step of length h, q -> u + (q - u) e^(-h/tau) and the
    delivery grows by u h + (q - u) tau (1 - e^(-h/tau)) (the ODE's solution, written out here)."""
    c, q, total = [0.0], 0.0, 0.0
    for h, u in zip(np.diff(times).tolist(), np.asarray(flows, dtype=float).tolist()):
        e = np.exp(-h / tau)
        total += u * h + (q - u) * tau * (1.0 - e)
        q = u + (q - u) * e
        c.append(total)
    return np.array(c)
