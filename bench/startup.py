"""The engineer's loop, timed: start-up of the commands, an up-to-date re-run, the outputs stage and the
post-processor, each in fresh processes, best of --runs, against its goal (quiet 2-core machine).

Run: .venv/bin/python bench/startup.py [--runs 5] [--moves 100000]
Rows:
- `robohm run` on an unchanged job (up to date): <= 0.5 s
- `import pipeline.run` (no goal: what a full run loads before it starts)
- `robohm --help`, `robohm --version`: <= 0.25 s
- `robohm fk` one pose: <= 0.4 s
- `robohm init DIR --text HI`: <= 0.5 s; `--model` of a 1 MB STL: <= 1.5 s
- the outputs stage (pictures, viewer, glb, report) of samples/zigzag-laser (a 10 mm part), from its
  log: after an edit that leaves the motion as it was (the edit loop: [post] program_number): <= 1.5 s;
  a first run, nothing cached, is printed beside it
- 100k MOVEX moves written and verified (write_program, which verifies the text before it writes):
  <= 1.0 s; with the paper cell's checks (collisions, the loaded arm): <= 1.5 s (its speed before the
  tool bodies and the sag check); 1M moves with the paper cell's checks: <= 8 s (with --million)
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
ROBOHM = [str(BIN / "robohm")] if (BIN / "robohm").is_file() else [sys.executable, "-m", "pipeline.cli"]


def best(runs: int, argv: list[str], setup=None) -> float:
    """The shortest wall time (s) of `runs` fresh processes of argv (setup() before each)."""
    times = []
    for _ in range(runs):
        if setup is not None:
            setup()
        t = time.perf_counter()
        r = subprocess.run(argv, capture_output=True, text=True)
        times.append(time.perf_counter() - t)
        if r.returncode != 0:
            raise SystemExit(f"{' '.join(argv)}: exit {r.returncode}: {r.stderr.strip()[:300]}")
    return min(times)


def row(what: str, seconds: float, goal: float | None) -> None:
    verdict = "" if goal is None else ("  met" if seconds <= goal else "  NOT MET")
    target = "" if goal is None else f" (goal <= {goal:g} s)"
    print(f"{what:60s} {seconds:7.2f} s{target}{verdict}")


def outputs_seconds(job: Path) -> float:
    """The outputs stage's time (s) in the job's last log."""
    log = (job / "out" / "robohm.log").read_text(encoding="utf-8")
    return float(re.search(r"writing the outputs[:,] pictures, viewer and report: (\d+\.\d+) s", log).group(1))


def post_seconds(runs: int, moves: int, cell: bool) -> float:
    """write_program of a dense zigzag of `moves` moves (bench/post.py's path), in fresh processes."""
    code = (
        "import sys, time, tempfile\n"
        f"sys.path.insert(0, {str(ROOT / 'bench')!r})\n"
        "from pathlib import Path\n"
        "from post import dense_path\n"
        "from postproc.nachi import write_program\n"
        "from postproc.settings import NachiSettings, VerifySettings\n"
        "from robot.model import load_robot\n"
        "model = load_robot('nachi_sc300f02')\n"
        f"path = dense_path({moves})\n"
        "vs = None\n"
        + (
            "from pipeline.celltools import cell_checks\nfrom robot.cell import load_cell\n"
            "vs = VerifySettings(**cell_checks(load_cell('paper_cell'), model))\n"
            if cell
            else ""
        )
        + "with tempfile.TemporaryDirectory() as tmp:\n"
        "    t = time.perf_counter()\n"
        "    write_program(model, path, Path(tmp), 1, NachiSettings(number=1), verify_settings=vs)\n"
        "    print(time.perf_counter() - t)\n"
    )
    out = []
    for _ in range(runs):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"post bench: {r.stderr.strip()[-600:]}")
        out.append(float(r.stdout.strip().splitlines()[-1]))
    return min(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="fresh processes per row (the best is printed)")
    ap.add_argument("--moves", type=int, default=100_000, help="moves of the post-processor row")
    ap.add_argument("--million", action="store_true", help="also 1,000,000 moves with the paper cell's checks")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        job = tmp / "zigzag-laser"
        shutil.copytree(ROOT / "samples" / "zigzag-laser", job, ignore=shutil.ignore_patterns("out*", ".robohm-cache"))
        subprocess.run([*ROBOHM, "run", str(job), "--quiet"], check=True, capture_output=True)
        first = outputs_seconds(job)
        row("robohm run, an unchanged job (up to date)", best(args.runs, [*ROBOHM, "run", str(job)]), 0.5)
        row("import pipeline.run", best(args.runs, [sys.executable, "-c", "import pipeline.run"]), None)
        row("robohm --help", best(args.runs, [*ROBOHM, "--help"]), 0.25)
        row("robohm --version", best(args.runs, [*ROBOHM, "--version"]), 0.25)
        row("robohm fk, one pose", best(args.runs, [*ROBOHM, "fk", "--joints", "0", "90", "0", "0", "-90", "0"]), 0.4)
        init = tmp / "init"
        row(
            "robohm init DIR --text HI",
            best(args.runs, [*ROBOHM, "init", str(init), "--text", "HI", "--force"], lambda: shutil.rmtree(init, True)),
            0.5,
        )
        stl = tmp / "part.stl"
        subprocess.run(
            [sys.executable, "-c", f"import trimesh; trimesh.creation.icosphere(5, 30.0).export({str(stl)!r})"],
            check=True,
        )
        row(
            f"robohm init DIR --model a {stl.stat().st_size / 2**20:.1f} MB STL",
            best(args.runs, [*ROBOHM, "init", str(init), "--model", str(stl)], lambda: shutil.rmtree(init, True)),
            1.5,
        )
        # the edit loop: a [post] key that leaves the motion as it was; every picture comes from the cache
        toml = job / "job.toml"
        edits = []
        for k in range(args.runs):
            toml.write_text(re.sub(r"program_number = \d+", f"program_number = {20 + k}", toml.read_text()))
            subprocess.run([*ROBOHM, "run", str(job), "--quiet"], check=True, capture_output=True)
            edits.append(outputs_seconds(job))
        row("outputs stage of a 10 mm part, after a [post] edit", min(edits), 1.5)
        row("outputs stage of a 10 mm part, first run (nothing cached)", first, None)
    row(f"{args.moves:,} MOVEX moves written and verified", post_seconds(args.runs, args.moves, False), 1.0)
    row(f"{args.moves:,} MOVEX moves, with the paper cell's checks", post_seconds(args.runs, args.moves, True), 1.5)
    if args.million:
        row("1,000,000 MOVEX moves written and verified, paper cell", post_seconds(args.runs, 1_000_000, True), 8.0)


if __name__ == "__main__":
    main()
