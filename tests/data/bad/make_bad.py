"""Writes the small hostile inputs of tests/test_bad_inputs.py into this folder (run it to regenerate).

Each file is one case class of issue 13: a program line the verifier must not pass, a damaged
mesh, scan, probe grid, font, marker layout or calibration. The committed files are what the
tests read; this script documents how each was made.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import manifold3d as m3
import numpy as np
import open3d as o3d
import trimesh

from postproc.nachi import write_program
from robot.model import load_robot
from robot.poses import pose_matrix
from slicing.crosssection import from_manifold
from slicing.fonts import font_path
from slicing.parametric import block_toolpath
from vision.surface import fit_probe_surface, read_points

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
CRLF = "\r\n"


def programs() -> None:
    """programs/<case>/SC300F-01-A.NNN: robohm's verified program of a small block, one fault per case."""
    out = HERE / "programs"
    shutil.rmtree(out, ignore_errors=True)
    nachi = load_robot("nachi_sc300f02")
    path = block_toolpath((10, 10, 1), 0.5, 2.0, 0.3).transformed(
        pose_matrix([0, -1600, 1000, 0, 0, 0])[0], frame="base"
    )
    good = out / "ok"
    write_program(nachi, path, good, 1)
    text = (good / "SC300F-01-A.001").read_bytes().decode("ascii")
    lines = text.split(CRLF)[:-1]  # the last element is the empty string after the final CRLF
    moves = [k for k, ln in enumerate(lines) if ln.startswith("MOVEX") and ",M1X,L," in ln]
    m = moves[len(moves) // 2]

    def target(line: str, values: str) -> str:
        head, rest = line.split(",(", 1)
        return head + ",(" + values + ")" + rest.split(")", 1)[1]

    def case(name: str, body: list[str] | str, files: dict[str, str] | None = None) -> None:
        folder = out / name
        folder.mkdir(parents=True)
        data = body if isinstance(body, str) else CRLF.join(body) + CRLF
        (folder / "SC300F-01-A.001").write_bytes(data.encode("ascii"))
        for fname, ftext in (files or {}).items():
            (folder / fname).write_bytes(ftext.encode("ascii"))

    def edit(k: int, new: str) -> list[str]:
        return lines[:k] + [new] + lines[k + 1 :]

    line = lines[m]
    case("lowercase-movex", edit(m, target(line, "9000.000,0.000,0.000,0.000,0.000,180.000").replace("MOVEX", "movex")))
    case("five-values", edit(m, target(line, "0.000,-1600.000,1000.000,0.000,0.000")))
    case("work-frame", edit(m, line.replace(",M1X,", ",M1W,")))
    case("cr-only", CRLF.join(lines).replace(CRLF, "\r") + "\r")
    case("empty", "")
    case("garbage", ["this is not a robot program", "END"])
    case("end-only", ["END"])
    case("speed-zero", edit(m, re.sub(r",S=[0-9.]+,", ",S=0,", line)))
    case("speed-negative", edit(m, re.sub(r",S=[0-9.]+,", ",S=-10.0,", line)))
    case("accuracy-9", edit(m, re.sub(r"^MOVEX A=\d", "MOVEX A=9", line)))
    case("tool-9999", edit(m, line.replace(",H=1,", ",H=9999,")))
    case("unknown-instruction", edit(m, "SPLASH O11"))
    case("flow-control", lines[:m] + ["IF V1%=1", "GOTO *SKIP", "ENDIF", "*SKIP"] + lines[m:])
    case("missing-end", lines[:-1])
    case("self-callp", lines[:-1] + ["CALLP 1", "END"])
    case("nan", edit(m, target(line, "nan,-1600.000,1000.000,0.000,0.000,180.000")))
    case("inf", edit(m, target(line, "0.000,inf,1000.000,0.000,0.000,180.000")))
    case("huge-exponent", edit(m, target(line, "1e308,-1600.000,1000.000,0.000,0.000,180.000")))
    case("truncated-line", edit(m, line[: len(line) // 2]))
    case("output-99999", edit(m, "SETM O99999,1"))
    case("delay-1e12", edit(m, "DELAY 1e12"))
    case("unreachable", edit(m, target(line, "9000.000,-1600.000,1000.000,0.000,0.000,180.000")))
    case("missing-chunk", ["' main", "CALLP 2", "END"])
    case("comment-glued-to-end", lines[:-1] + ["END'"])  # found by the fuzz suite: PASSED before
    case("multitask", lines[:m] + ["FORKMCR 71,26"] + lines[m:])  # real FD robohm does not simulate
    enable = next(k for k, ln in enumerate(lines) if ln == "SETM O11,1")
    case("setm-spacing", edit(enable, "SETM O1 ,1"))  # found by make fuzz: read as a signal and PASSED
    # J5 = 0: the wrist singularity; J1..J6 of a pose whose wrist centre is 31 mm from the J1 axis
    joint = "MOVEX A=1P,AC=0,SM=0,M1J,P,({}),R=10.0,H=1,MS"
    case("wrist-singular", [joint.format("-90.000,80.000,-30.000,0.000,0.000,0.000"), "END"])
    case("shoulder-singular", [joint.format("130.828,117.615,48.699,95.069,109.150,-111.164"), "END"])
    # both targets clear of the wrist singularity, the joint move between them through J5 = 0
    case(
        "wrist-crossed-by-joint-move",
        [
            joint.format("-90.000,80.000,-30.000,0.000,-30.000,0.000"),
            joint.format("-90.000,80.000,-30.000,0.000,30.000,0.000"),
            "END",
        ],
    )


def meshes() -> None:
    box = trimesh.creation.box((10.0, 10.0, 10.0))
    v = box.vertices.copy()
    v[0] = np.nan
    trimesh.Trimesh(v, box.faces, process=False).export(HERE / "nan-vertex.stl")
    cube = ["v 0 0 0", "v 10 0 0", "v 10 10 0", "v 0 10 0", "v 0 0 10", "v 10 0 10", "v 10 10 10", "v 0 10 10"]
    faces = [
        "f 0 3 2",
        "f 1 3 2",
        "f 1 2 6",
        "f 1 6 5",
        "f 5 6 7",
        "f 5 7 8",
        "f 4 8 7",
        "f 4 7 3",
        "f 1 5 8",
        "f 1 8 4",
        "f 2 3 7",
        "f 2 7 6",
    ]
    (HERE / "face-index-zero.obj").write_text("\n".join(cube + faces) + "\n", encoding="ascii")
    huge = trimesh.creation.box((1e9, 1e9, 1e9))
    huge.export(HERE / "huge-1e9mm.stl")
    a = trimesh.creation.box((20.0, 20.0, 20.0))
    a.apply_translation((10.0, 10.0, 10.0))
    b = trimesh.creation.box((20.0, 20.0, 20.0))
    b.apply_translation((30.0, 30.0, 10.0))
    trimesh.util.concatenate([a, b]).export(HERE / "two-boxes-sharing-an-edge.stl")
    inches = trimesh.creation.box(np.array([60.0, 60.0, 40.0]) / 25.4)  # a 60 mm part written in inches
    inches.apply_translation((0.0, 0.0, 20.0 / 25.4))
    inches.export(HERE / "part-60mm-in-inches.stl")


def measurements() -> None:
    probe = (ROOT / "samples" / "boeing-board" / "probe.csv").read_text(encoding="utf-8").rstrip("\n").split("\n")
    cut = probe[:-1] + [probe[-1].rsplit(",", 1)[0] + ",7"]
    (HERE / "probe-last-value-cut.csv").write_text("\n".join(cut) + "\n", encoding="utf-8")
    (HERE / "probe-short-row.csv").write_text(
        "\n".join(probe[:-1] + [probe[-1].rsplit(",", 1)[0]]) + "\n", encoding="utf-8"
    )
    rng = np.random.default_rng(13)
    x, y = np.meshgrid(np.linspace(-300, 300, 60), np.linspace(-1900, -1500, 30))
    pts = np.column_stack([x.ravel(), y.ravel(), 740.0 + 0.01 * x.ravel() + rng.normal(0, 0.05, x.size)])
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(pts)
    for ext in ("ply", "pcd"):
        full = HERE / f"scan-full.{ext}"
        o3d.io.write_point_cloud(str(full), pc, write_ascii=False)
        raw = full.read_bytes()
        (HERE / f"scan-truncated.{ext}").write_bytes(raw[: len(raw) // 2])
        full.unlink()


def vision_files() -> None:
    seat = ROOT / "samples" / "bearing-seat"
    rows = [ln for ln in (seat / "markers.csv").read_text(encoding="utf-8").splitlines()]
    mirrored = []
    for ln in rows:
        parts = [p.strip() for p in ln.split(",")]
        try:
            mid, x, yv, z = int(parts[0]), float(parts[1]), float(parts[2]), float(parts[3])
            mirrored.append(f"{mid},{-x:g},{yv:g},{z:g}")
        except (ValueError, IndexError):
            mirrored.append(ln)
    (HERE / "markers-mirrored.csv").write_text("\n".join(mirrored) + "\n", encoding="utf-8")
    (HERE / "markers-binary.csv").write_bytes(bytes(range(256)) * 4)
    calib = json.loads((seat / "stereo.json").read_text(encoding="utf-8"))
    zero = dict(calib, t=[0.0, 0.0, 0.0])
    (HERE / "stereo-zero-baseline.json").write_text(json.dumps(zero, indent=1), encoding="utf-8")
    (HERE / "stereo-null-rms.json").write_text(json.dumps(dict(calib, rms=None), indent=1), encoding="utf-8")


def other_files() -> None:
    font, _ = font_path("dejavu-sans")
    (HERE / "truncated.ttf").write_bytes(Path(font).read_bytes()[:2048])
    (HERE / "deep.toml").write_text("[job]\nname = " + "[" * 2000 + "]" * 2000 + "\n", encoding="ascii")
    base = (ROOT / "robot" / "robots" / "nachi_sc300f02.toml").read_text(encoding="utf-8")
    for name, prefix in (("robot-prefix-traversal.toml", "../../../../x/PWNED"), ("robot-prefix-long.toml", "X" * 300)):
        (HERE / name).write_text(
            base.replace('program_prefix = "SC300F-01"', f'program_prefix = "{prefix}"'), encoding="utf-8"
        )
    (HERE / "toolpath-nan.json").write_text(
        json.dumps(
            {
                "format": "robohm-toolpath/1",
                "frame": "base",
                "points": [[0, -1600, 1000], [float("nan"), -1600, 1000]],
                "axis": [[0, 0, 1], [0, 0, 1]],
                "kind": [0, 1],
                "layer": [0, 0],
                "speed": [50, 10],
            }
        ),
        encoding="ascii",
    )


def real_files() -> None:
    """Issue 31's real-file cases: a closed object's cloud in metres, robohm's own probe surface sampled as
    a scan, a ring that touches itself, damaged toolpaths and a stiffness file with a column robohm
    does not know."""
    box = trimesh.creation.box((153.0, 147.0, 113.0))
    box.apply_translation((0.0, 0.0, 56.5))
    pts, _ = trimesh.sample.sample_surface(box, 397, seed=3)
    np.savetxt(HERE / "scan-closed-box-in-metres.xyz", pts / 1000.0, fmt="%.6f")
    probe = fit_probe_surface(read_points(ROOT / "samples" / "boeing-board" / "probe.csv"))
    x0, x1, y0, y1 = probe.domain
    xy = np.random.default_rng(31).uniform([x0, y0], [x1, y1], (3600, 2))  # scattered: a scan, not a probe grid
    exact = np.column_stack([xy, probe.height(xy[:, 0], xy[:, 1])])
    np.savetxt(HERE / "scan-exact-probe-surface.xyz", exact, fmt="%.6f")
    c = (
        m3.Manifold.cube([60, 20, 10])
        + m3.Manifold.cube([20, 40, 10]).translate([0, 20, 0])
        + m3.Manifold.cube([40, 20, 10]).translate([20, 40, 0])
    )
    closing = trimesh.creation.box((20.0, 20.0, 10.0))
    closing.apply_translation((70.0, 30.0, 5.0))  # touches the C's two tips along vertical edges
    trimesh.util.concatenate([from_manifold(c), closing]).export(HERE / "ring-touching-itself.stl")
    good = block_toolpath()
    arrays = dict(
        format=np.array("robohm-toolpath/1"),
        axis=good.axis,
        kind=good.kind,
        layer=good.layer,
        speed=good.speed,
        frame=np.array("part"),
        meta=np.array("{}"),
        width=good.width,
    )
    far = good.points.copy()
    far[3, 0] = 1e308
    np.savez(HERE / "toolpath-1e308.npz", points=far, **arrays)
    np.savez(HERE / "toolpath-objects.npz", points=np.array([{"a": 1}], dtype=object), **arrays)  # pickled objects
    np.savez(HERE / "toolpath-column.npz", points=good.points[:, :, None], **arrays)  # (N, 3, 1)
    np.savez(HERE / "toolpath-full.npz", points=good.points, **arrays)
    raw = (HERE / "toolpath-full.npz").read_bytes()
    (HERE / "toolpath-cut.npz").write_bytes(raw[: len(raw) // 2])
    (HERE / "toolpath-full.npz").unlink()
    header = "q1,q2,q3,q4,q5,q6,fx,fy,fz,mx,my,mz,dx,dy,dz,temp"
    rows = [",".join(["10"] * 6 + ["1500", "1500", "-2000", "400", "400", "400", "0.1", "0.1", "0.1", "21"])] * 8
    (HERE / "stiffness-unknown-column.csv").write_text("\n".join([header, *rows]) + "\n", encoding="ascii")


if __name__ == "__main__":
    programs()
    meshes()
    measurements()
    vision_files()
    other_files()
    real_files()
