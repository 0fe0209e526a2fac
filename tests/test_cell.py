"""The cell model and physical verification: tools, collisions, the build plate, buildability, chunks."""

import shutil
from dataclasses import replace
from pathlib import Path

import fcl
import matplotlib.pyplot as plt
import numpy as np
import pytest
import trimesh
from conftest import TINY, cli

from pipeline.celltools import cell_checks
from pipeline.run import run_job
from postproc.motion import ToolUse
from postproc.nachi import program_texts
from postproc.nachi_parse import parse_program, scan_moves
from postproc.settings import VerifySettings
from postproc.verify import built_heights, verify
from robot import collision
from robot.cell import Solid, load_cell
from robot.collision import CellCollisions
from robot.exceptions import InputError
from robot.interpolation import interpolate_poses
from robot.kinematics import fk, fk_and_origins, ik, joint_origins
from robot.poses import pose_matrix
from slicing.buildability import overhang
from slicing.parametric import block, block_toolpath
from slicing.parts import load_model
from slicing.toolpath import DEPOSIT, MACHINE, TRAVEL, Toolpath

ROOT = Path(__file__).resolve().parents[1]
PAPER_CELL = (ROOT / "robot" / "cells" / "paper_cell.toml").read_text()


def job_with_cell(tmp_path: Path, cell_text: str, job_text: str = TINY, name: str = "job") -> Path:
    job = tmp_path / name
    job.mkdir()
    (job / "cell.toml").write_text(cell_text)
    (job / "job.toml").write_text(job_text + '[cell]\nfile = "cell.toml"\n')
    return job


# ---- the cell file ----------------------------------------------------------------------------


def test_paper_cell_reads_its_tools_and_plate():
    cell = load_cell("paper_cell")
    assert cell.table_top_z == 735.0 and cell.table_xy == (-900.0, 900.0, -2200.0, -1200.0)
    assert {t.name: t.h for t in cell.tools.values()} == {"extruder": 1, "laser": 2, "ink": 3, "spindle": 4}
    assert cell.tool("extruder").mass_kg == 227 and np.allclose(cell.tool("spindle").tcp[:3, 3], [0, 0, 285])
    assert cell.provisional and cell.tool_change.mode == "pause"


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.replace("min_clearance_mm = 20.0", "min_clearance_mm = 20.0\ncolour = 1"), "unknown key 'colour'"),
        (lambda s: s.replace("h = 3\n", "", 1), "missing key 'h'"),
        (lambda s: s.replace("h = 3\n", "h = 1\n", 1), "both have h = 1"),
        (lambda s: s.replace('kind = "ink"', 'kind = "paint"'), "kind = 'paint'"),
        (
            lambda s: s + '\n[[fixture]]\nname = "clamp"\nshape = "mesh"\nfile = "open.stl"\n',
            "open.stl' is not a closed mesh",
        ),
    ],
)
def test_bad_cell_files_are_one_clear_line(capsys, tmp_path, edit, message):
    job = job_with_cell(tmp_path, edit(PAPER_CELL))
    box = trimesh.creation.box([10, 10, 10])
    trimesh.Trimesh(box.vertices, box.faces[:-2]).export(job / "open.stl")  # two faces missing: not closed
    code, _, err = cli(capsys, "run", job)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (job / "out").exists() and not (job / "out.failed").exists()


def test_unknown_tool_name_is_bad_input(capsys, tmp_path):
    job = job_with_cell(tmp_path, PAPER_CELL, TINY.replace('tool = "laser"', 'tool = "welder"'))
    code, _, err = cli(capsys, "run", job)
    assert code == 2 and "no tool named 'welder'" in err and "laser" in err


# ---- collision queries against a second library's view ------------------------------------------


def _table_clearance(model, cell, q: np.ndarray) -> np.ndarray:
    """The links' distance (N,) mm from the table box, measured independently of fcl: a point's distance
    to an axis-aligned box, densely along each capsule's axis, less the capsule's radius."""
    lo = cell.table.T[:3, 3] - np.asarray(cell.table.size) / 2
    hi = cell.table.T[:3, 3] + np.asarray(cell.table.size) / 2
    o = joint_origins(model, q)
    best = np.full(len(q), np.inf)
    t = np.linspace(0, 1, 400)[None, :, None]
    for i in range(6):
        if model.link_radius[i] <= 0:
            continue
        seg = o[:, i, None] + t * (o[:, i + 1, None] - o[:, i, None])  # (N,400,3)
        d = np.linalg.norm(np.maximum(np.maximum(lo - seg, seg - hi), 0.0), axis=2).min(axis=1)
        best = np.minimum(best, d - model.link_radius[i])
    return best


def test_link_capsules_match_trimesh_distances(nachi, rng):
    """The clearance the checker reports is the distance between the link capsules and the table,
    measured independently (_table_clearance)."""
    cell = load_cell("paper_cell")
    q = rng.uniform([-120, 40, -90, -90, -100, -90], [-60, 110, 0, 90, -20, 90], (6, 6))
    cc = CellCollisions(cell, nachi)
    compared = 0
    for n, best in enumerate(_table_clearance(nachi, cell, q).tolist()):
        r = cc.check(q[n : n + 1], np.array([1]))
        if best > 1.0:  # clear of the table: the checker's smallest clearance is that distance
            assert r.min_clearance_to == "table" and abs(r.min_clearance_mm - best) < 1.0
            assert r.first is None or r.first.clearance == (best < cell.min_clearance_mm)
            compared += 1
    assert compared >= 3


def test_smallest_clearance_over_many_configurations(nachi, rng):
    """Over a batch, the smallest clearance (fcl on the pairs the boxes cannot rule out) is the smallest
    of the independent distances, found at its configuration."""
    cell = load_cell("paper_cell")
    q = rng.uniform([-100, 70, -40, -60, -90, -90], [-80, 100, -10, 60, -50, 90], (300, 6))
    best = _table_clearance(nachi, cell, q)
    clear = best > 1.0
    assert clear.sum() > 100
    q, best = q[clear], best[clear]
    r = CellCollisions(cell, nachi, clearance=0.0).check(q, np.ones(len(q), int))
    assert r.min_clearance_to == "table" and abs(r.min_clearance_mm - best.min()) < 1.0
    assert best[r.min_clearance_at] - best.min() < 1.0


def test_a_large_fixture_mesh_is_checked_exactly_and_measured_by_its_box(nachi, tmp_path):
    """A fixture mesh of 20,480 faces (more than BOX_FACES): a configuration whose arm passes through it is
    a collision with it (the exact mesh, its tree built on demand); the smallest clearance is measured to
    its bounding box, never more than the independent distance to the sphere it approximates."""
    ball = trimesh.creation.icosphere(5, 100.0)
    assert len(ball.faces) > collision.BOX_FACES
    ball.export(tmp_path / "ball.stl")
    q0 = np.array([-90.0, 80.0, -20.0, 0.0, -60.0, 0.0])
    centre = joint_origins(nachi, q0[None])[0, 4]  # the wrist of q0
    xyz = [round(float(v), 3) for v in centre]
    (tmp_path / "cell.toml").write_text(
        PAPER_CELL + f'\n[[fixture]]\nname = "ball"\nshape = "mesh"\nfile = "ball.stl"\nxyz = {xyz}\n'
    )
    cell = load_cell(tmp_path / "cell.toml")
    cc = CellCollisions(cell, nachi, clearance=0.0)
    hit = cc.check(q0[None], np.array([1])).first
    assert hit is not None and hit.obstacle == "ball"
    far = q0 + np.array([[60.0, 0, 0, 0, 0, 0], [75.0, 0, 0, 0, 0, 0], [90.0, 0, 0, 0, 0, 0]])
    r = cc.check(far, np.ones(3, int))
    o = joint_origins(nachi, far)
    t = np.linspace(0, 1, 400)[None, :, None]
    sphere = np.inf
    for i in range(6):
        if nachi.link_radius[i] > 0:
            seg = o[:, i, None] + t * (o[:, i + 1, None] - o[:, i, None])
            d = np.linalg.norm(seg - centre, axis=2).min() - 100.0 - nachi.link_radius[i]
            sphere = min(sphere, d)
    best = min(sphere, float(_table_clearance(nachi, cell, far).min()))
    assert r.first is None and 0 < r.min_clearance_mm <= best + 1e-6
    assert r.min_clearance_to in ("table", "ball's bounding box")


def test_tool_body_and_part_as_built(nachi):
    """The tool reaches the TCP: its nozzle hits the plate 1 mm under it (1 mm deep), its head when the TCP
    goes well below; the part counts only as far as it is built."""
    cell = load_cell("paper_cell")
    laser = cell.tool("laser")
    held = nachi.with_tool(laser.tcp)
    z = [736, 734, 650]  # 1 mm above the plate (z 735), 1 mm under it, and 85 mm under it
    T = pose_matrix(np.array([[0, -1600, zi, 0, 0, 180] for zi in z]))
    Q, ok = ik(held, T)
    q = np.array([Q[i][np.argmax(ok[i])] for i in range(len(z))])
    assert np.allclose(fk(held, q)[:, :3, 3], T[:, :3, 3], atol=1e-6)
    cc = CellCollisions(cell, replace(nachi, link_radius=None))  # the tool alone
    assert cc.check(q[:1], np.array([laser.h])).first is None
    hit = cc.check(q[1:2], np.array([laser.h])).first
    assert hit is not None and (hit.robot_part, hit.obstacle) == ("laser nozzle", "table")
    assert 0 <= hit.depth_mm - 1.0 <= collision.RETRACT_TOLERANCE_MM and not hit.clearance
    deep = cc.check(q[2:], np.array([laser.h])).first  # the head's end (60 mm up the tool) is 25 mm under the plate
    assert deep is not None and deep.robot_part == "laser head" and 0 <= deep.depth_mm - 25.0 <= 1e-3
    # a 200 mm tall block under the TCP: nothing built yet -> clear; built to 100 mm -> the tool dips into it
    part = block((300, 300, 200))
    part.apply_transform(pose_matrix([0, -1600, 735, 0, 0, 0])[0])
    T2 = pose_matrix(np.array([[0, -1600, 735 + 120, 0, 0, 180]]))
    Q2, ok2 = ik(held, T2)
    q2 = Q2[0][np.argmax(ok2[0])][None]
    cc = CellCollisions(cell, nachi, [(part, np.array([0.0, 0.0, 1.0]))])
    assert cc.check(q2, np.array([laser.h]), np.array([0]), np.array([-np.inf])).first is None
    assert cc.check(q2, np.array([laser.h]), np.array([0]), np.array([735 + 110.0])).first is None  # 10 mm under
    built = cc.check(q2, np.array([laser.h]), np.array([0]), np.array([735 + 140.0])).first
    assert built is not None and built.obstacle == "the part as built so far" and built.robot_part == "laser nozzle"
    assert 0 <= built.depth_mm - 20.0 <= 1e-3  # the nozzle's tip 20 mm inside the part as built, along its axis
    whole = cc.check(q2, np.array([laser.h]), np.array([0]), np.array([735 + 200.0])).first
    assert whole is not None and whole.robot_part == "laser head" and 0 <= whole.depth_mm - 20.0 <= 1e-3


def test_built_heights_of_a_layered_path():
    pts = np.array([[0, 0, 1.0], [1, 0, 1.0], [1, 0, 3.0], [0, 0, 2.0], [1, 0, 2.0], [1, 0, 2.5], [0, 0, 2.5]])
    kind = np.array([TRAVEL, DEPOSIT, TRAVEL, DEPOSIT, DEPOSIT, MACHINE, MACHINE])
    layer = np.array([0, 0, 1, 1, 1, 2, 2])
    meta = {"operation_first_layer": [0, 2]}  # deposition (layers 0, 1), then machining (layer 2)
    path = Toolpath(pts, np.tile([0.0, 0, 1], (7, 1)), kind, layer, np.ones(7), frame="base", meta=meta)
    op, h = built_heights(path)
    assert np.array_equal(op, [0, 0, 0, 0, 0, 1, 1]) and np.array_equal(h[:2], [-np.inf, -np.inf])
    assert np.array_equal(h[2:5], [1.0, 1.0, 1.0]) and np.all(h[5:] == np.inf)


# ---- whole jobs ---------------------------------------------------------------------------------


def test_a_fixture_across_the_path_fails_and_passes_when_moved(capsys, tmp_path):
    clamp = '\n[[fixture]]\nname = "clamp"\nxyz = [0, -1600, 1000]\nsize = [150, 150, 150]\n'
    job = job_with_cell(tmp_path, PAPER_CELL + clamp)
    code, _, err = cli(capsys, "run", job)  # the clamp stands where the tool works: a planning failure
    assert code == 3 and "runs into 'clamp'" in err and "layer" in err
    assert "clamp" in (job / "out.failed" / "problems.txt").read_text() and not (job / "out").exists()
    (job / "cell.toml").write_text(PAPER_CELL + clamp.replace("[0, -1600, 1000]", "[600, -1300, 800]"))
    code, out, err = cli(capsys, "run", job)
    assert code == 0, err
    assert "smallest clearance" in out
    assert not (job / "out.failed").exists()  # the good run removed the old failure report


def test_a_low_placement_pushes_the_robot_through_the_table(capsys, tmp_path):
    low = TINY.replace("transform = [0, -1600, 735, 0, 0, 0]", 'transform = [0, -1600, 400, 0, 0, 0]\non = "free"')
    job = job_with_cell(tmp_path, PAPER_CELL, low)
    code, _, err = cli(capsys, "run", job)
    assert code == 4 and "collides with table" in err


def test_an_overhang_fails_planar_planning_and_passes_multi_axis(capsys, tmp_path):
    """The bearing seat's boss overhangs (its underside faces down): planar planning refuses it
    (exit 3, naming the area and the fix); the sample itself (multi_axis = true) is built."""
    seat = ROOT / "samples" / "bearing-seat" / "bearing_seat.step"
    job = tmp_path / "planar"
    job.mkdir()
    shutil.copy(seat, job / "part.step")
    (job / "job.toml").write_text(
        '[model]\nfile = "part.step"\n[process]\ntool = "laser"\nlayer_height_mm = 5\ntrack_width_mm = 10\n'
    )
    code, _, err = cli(capsys, "run", job)
    assert code == 3 and "planar layers" in err and "mm^2" in err and "multi_axis = true" in err
    o = overhang(load_model(job / "part.step"))
    # the boss (r 25, 40.5 long) faces down more than 45 deg from vertical within 45 deg of its lowest
    # line: an arc of r * pi / 2, from z = 40 up to 40 + r (1 - cos 45)
    assert o is not None and abs(o.area_mm2 - 25 * np.pi / 2 * 40.5) < 0.01 * o.area_mm2
    assert abs(o.z_min - 40.0) < 0.01 and abs(o.z_max - (40 + 25 * (1 - np.cos(np.pi / 4)))) < 0.5
    assert (job / "out.failed" / "problems.txt").is_file()
    # the failure report draws the faces that would print on air, in red (the picture holds red pixels)
    report = (job / "out.failed" / "report.html").read_text()
    assert "<h2>The problem</h2>" in report
    rgb = (plt.imread(job / "out.failed" / "problem.png")[..., :3] * 255).astype(int)
    red = np.all(np.abs(rgb - [214, 39, 40]) < 12, axis=-1)
    assert red.sum() > 500, red.sum()


def test_the_text_job_lands_on_the_build_plate(tmp_path):
    job = tmp_path / "text"
    job.mkdir()
    (job / "job.toml").write_text(
        '[model]\ntext = "HM"\nheight_mm = 40\ndepth_mm = 2\n[process]\nkind = "ink"\nlayer_height_mm = 2\n'
        "track_width_mm = 3\n[placement]\nstep_mm = 200\nangles_deg = [0]\n"
    )
    r = run_job(job)
    assert r.code == 0, r.message
    path = Toolpath.from_npz(job / "out" / "toolpath_robot.npz")
    work = path.points[path.kind != TRAVEL]
    layer_top = 2.0  # one layer of 2 mm: the tool works at its top
    assert np.allclose(work[:, 2], load_cell("paper_cell").table_top_z + layer_top, atol=1e-6)


def test_bearing_seat_uses_a_tool_per_operation_with_a_change_between(sample_run):
    out = sample_run("bearing-seat") / "out" / "programs"
    (program,) = sorted(out.glob("*-A.*"))
    prog = parse_program(program)
    tools, changes, last = [], 0, None
    for i in prog.instructions:
        if i.kind == "move":
            if last is not None and i.tool != last:
                assert changes, f"line {i.line}: H={last} -> H={i.tool} without a tool change"
                changes = 0
            last = i.tool
            tools.append(i.tool)
        elif i.kind == "wait_input":
            changes += 1
    cell = load_cell(ROOT / "samples" / "bearing-seat" / "cell.toml")
    assert set(tools) == {cell.tool("laser").h, cell.tool("spindle").h}


def test_every_chunk_starts_with_a_joint_move_and_ends_with_outputs_off(sample_run):
    programs = sorted((sample_run("fpm-large") / "out" / "programs").glob("*-A.*"))
    main_prog, chunks = programs[0], programs[1:]
    assert len(chunks) > 1 and "layers" in main_prog.read_text()
    for f in chunks:
        steps = [i for i in parse_program(f).instructions if i.kind not in ("comment", "blank", "end")]
        assert steps[0].kind == "move" and steps[0].target_kind == "joints", f.name
        state = {}
        for i in steps:
            if i.kind == "set_output":
                state[i.port] = i.value
        assert not any(state.values()), f"{f.name} ends with an output on"


def test_a_cell_file_edit_invalidates_the_cache(tmp_path):
    job = job_with_cell(tmp_path, PAPER_CELL)
    assert run_job(job).code == 0
    (job / "cell.toml").write_text(PAPER_CELL.replace("h = 2\n", "h = 7\n"))
    r = run_job(job)
    assert r.code == 0 and "post" in r.computed
    text = next((job / "out" / "programs").glob("*-A.*")).read_text()
    assert "H=7" in text and "H=2" not in text


def test_fcl_is_the_narrow_phase():
    """The checker's capsule is fcl's: two capsules 10 mm apart are 10 mm apart."""
    a = fcl.CollisionObject(fcl.Capsule(50, 200), fcl.Transform(np.eye(3), [0, 0, 0]))
    b = fcl.CollisionObject(fcl.Capsule(50, 200), fcl.Transform(np.eye(3), [110, 0, 0]))
    assert abs(fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()) - 10.0) < 1e-6
    with pytest.raises(InputError):
        load_cell(ROOT / "no-such-cell.toml")


def test_two_kinds_of_work_on_one_tool_need_no_change(nachi):
    """Deposit and machine segments on one tool number: no tool change, each kind on its own output."""
    p = block_toolpath((20, 20, 2), 1.0, 4.0).transformed(pose_matrix([0, -1600, 800, 0, 0, 0])[0], frame="base")
    kind = p.kind.copy()
    half = kind[len(kind) // 2 :]
    half[half == DEPOSIT] = MACHINE
    path = Toolpath(p.points, p.axis, kind, p.layer, p.speed, frame="base", meta=p.meta)
    tools = {DEPOSIT: ToolUse("head", 1, nachi.tool, 11), MACHINE: ToolUse("head", 1, nachi.tool, 14)}
    texts, report, _ = program_texts(nachi, path, tools=tools)
    (text,) = texts.values()
    assert report.ok and "tool change" not in text and "SETM O11,1" in text and "SETM O14,1" in text
    with pytest.raises(InputError, match="needs a \\[tool_change\\]"):  # two tool numbers and no change: refused
        program_texts(nachi, path, tools={**tools, MACHINE: ToolUse("spindle", 4, nachi.tool, 14)})


def test_a_part_without_a_plan_is_not_verified(nachi):
    """Collision queries that hold a part, but no planned path to say how much of it stands:
    NOT VERIFIED (never PASSED)."""
    cell = load_cell("paper_cell")
    path = block_toolpath().transformed(pose_matrix([0, -1600, 735, 0, 0, 0])[0], frame="base")
    part = block((10, 10, 1))
    part.apply_transform(pose_matrix([0, -1600, 735, 0, 0, 0])[0])
    checks = cell_checks(cell, nachi, [(part, np.array([0.0, 0.0, 1.0]))], [("deposit", 0)])
    tools = {DEPOSIT: ToolUse("extruder", 1, cell.tool("extruder").tcp, 11)}
    texts, report, _ = program_texts(nachi, path, verify_settings=VerifySettings(**checks), tools=tools)
    assert report.ok  # with the plan: checked, PASSED
    again = verify([scan_moves(t, n) for n, t in texts.items()], nachi, settings=VerifySettings(**checks))
    assert again.verdict == "NOT VERIFIED" and "no planned path" in str(again.unverified[0])


def test_chunked_collision_check_finds_the_same_first_hit(nachi, monkeypatch):
    """Configurations are checked in chunks (bounded memory): the first collision found, its index and
    the smallest clearance are those of one check over all of them at once."""
    cell = load_cell("paper_cell")
    laser = cell.tool("laser")
    held = nachi.with_tool(laser.tcp)
    z = np.r_[np.linspace(900, 740, 9), 650.0, 700.0]  # the tenth pose drives the tool body into the plate
    T = pose_matrix(
        np.column_stack([np.zeros(11), np.full(11, -1600.0), z, np.zeros(11), np.zeros(11), np.full(11, 180.0)])
    )
    Q, ok = ik(held, T)
    q = np.array([Q[i][np.argmax(ok[i])] for i in range(len(T))])
    whole = CellCollisions(cell, nachi).check(q, np.full(len(q), laser.h))
    monkeypatch.setattr(collision, "CHECK_CHUNK", 4)
    chunked = CellCollisions(cell, nachi).check(q, np.full(len(q), laser.h))
    assert whole.first is not None and whole.first.index == 9 and chunked.first == whole.first
    assert chunked.checked == whole.checked == 10
    assert (chunked.min_clearance_mm, chunked.min_clearance_at) == (whole.min_clearance_mm, whole.min_clearance_at)


def _broad_phase_hits(cc: CellCollisions, q: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The configurations whose own link or tool boxes meet a cell obstacle's (each one through FK)."""
    flange, o = fk_and_origins(cc._flange, q)
    tools, _ = cc._tool_boxes(flange, h)
    obstacles = cc._obstacle_boxes[None]
    links = collision._meets(cc._link_boxes(o), obstacles).any(axis=(1, 2))
    return np.flatnonzero(links | collision._meets(tools, obstacles).any(axis=(1, 2)))


def test_screening_in_groups_lets_through_every_configuration_near_an_obstacle(nachi):
    """The groups' grown boxes hold every member's own boxes: each configuration whose boxes meet an
    obstacle (found one by one) is a suspect, on joint paths of large and small steps near the table and
    a fixture, two tools changing mid-group among them."""
    cell = load_cell("paper_cell")
    at = np.eye(4)
    at[:3, 3] = (0.0, -1500.0, 800.0)
    cell = replace(cell, fixtures=(*cell.fixtures, Solid("fixture", "box", at, (300.0, 300.0, 300.0))))
    cc = CellCollisions(cell, nachi)
    tools = np.array(sorted(t.h for t in cell.tools.values()))
    rng = np.random.default_rng(12345)  # paths that pass near the plate and the fixture, and away
    for scale in (0.05, 0.5, 3.0):  # degrees a step: a dense path, a coarse one, jumps
        start = rng.uniform([-120, 40, -90, -90, -100, -90], [-60, 110, 0, 90, -20, 90])
        q = start + np.cumsum(rng.normal(0.0, scale, (3000, 6)), axis=0)
        h = tools[np.minimum(np.arange(3000) // 1003, len(tools) - 1)]
        near = _broad_phase_hits(cc, q, h)
        suspects = cc._suspects(q, h)
        assert len(near) and np.isin(near, suspects).all()
        assert scale > 1.0 or len(suspects) < len(q)  # on dense paths it screens configurations out


def _straight_moves(held, xyzrpy: np.ndarray, sample_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples of straight moves between poses xyzrpy (M,6) as the verifier makes them (robot.interpolation,
    then IK in the first pose's branch): joints (K,6) and the move each sample lies on (K,)."""
    owner, poses = interpolate_poses(pose_matrix(xyzrpy), sample_mm, 1.0)
    Q, ok = ik(held, poses, limits=False)
    b = int(np.argmax(ok[0]))
    assert ok[:, b].all()
    return Q[:, b], owner


def _beside_the_part(nachi, sample_mm: float = 5.0, beam: tuple | None = (320.0, -1180.0, 1560.0)):
    """A laser's straight moves over, into and beside a 300 x 150 x 100 mm block on the plate (with a
    fixture beside it, and a beam along y centred at `beam` (mm), if given), tilting on some: the
    checker, the samples (K,6), their moves, the tool, the moves' heights built (M,) (the nozzle's tip
    clear by -3 .. 8 mm of the part as built) and whether each move is flagged straight."""
    cell = load_cell("paper_cell")
    at, over = np.eye(4), np.eye(4)
    at[:3, 3] = (260.0, -1600.0, 780.0)
    over[:3, 3] = beam or (0.0, 0.0, 0.0)
    solids = (Solid("fixture", "box", at, (60.0, 60.0, 90.0)), Solid("beam", "box", over, (60.0, 400.0, 60.0)))
    cell = replace(cell, fixtures=(*cell.fixtures, *solids[: 1 if beam is None else 2]))
    part = trimesh.creation.box((300.0, 150.0, 100.0))
    part.apply_translation([0.0, -1600.0, 785.0])
    cc = CellCollisions(cell, nachi, parts=[(part, np.array([0.0, 0.0, 1.0]))])
    laser = cell.tool("laser")
    rng = np.random.default_rng(7)
    m = 60
    x = np.where(np.arange(m) % 2, 200.0, -200.0) + rng.uniform(-30, 30, m)  # across the block and past it
    y = -1600.0 + rng.uniform(-90, 90, m)
    z = 780.0 + rng.uniform(0.0, 120.0, m)
    tilt = np.where(rng.random(m) < 0.2, rng.uniform(-15, 15, m), 0.0)  # a fifth of the moves turn the tool
    poses = np.column_stack([x, y, z, tilt, np.zeros(m), np.full(m, 180.0)])
    q, move = _straight_moves(nachi.with_tool(laser.tcp), poses, sample_mm)
    built = z - rng.uniform(-3.0, 8.0, m)  # the part as built ends this far under each target's tip
    built[rng.random(m) < 0.1] = -np.inf  # nothing built yet
    return cc, q, move, laser.h, built, np.ones(m, dtype=bool)


@pytest.mark.parametrize("beam", [None, (290.0, -1180.0, 1560.0), (350.0, -1180.0, 1560.0), (280.0, -760.0, 2060.0)])
def test_screening_by_move_lets_through_every_configuration_near_the_part_or_the_cell(nachi, beam):
    """With a part, each straight move is screened at once: every configuration whose own boxes meet the
    part as built or a cell obstacle (found one by one) is a suspect. On the laser's moves over and into
    a block (some of them tilting the tool), and on joint-space paths falsely flagged straight (the check
    of the move's orientation and line refuses them: their boxes are grown instead)."""
    cc, q, move, h, built, straight = _beside_the_part(nachi, beam=beam)
    op = np.zeros(len(built), dtype=np.int64)
    hh = np.full(len(q), h)

    def near(q, move):
        flange, o = fk_and_origins(cc._flange, q)
        tools, _ = cc._tool_boxes(flange, hh[: len(q)])
        links = cc._link_boxes(o)
        pieces = cc._pieces_built(len(q), op[move], built[move])
        hits = [
            collision._meets(x, y).any(axis=(1, 2)) for x in (links, tools) for y in (cc._obstacle_boxes[None], pieces)
        ]
        return np.flatnonzero(np.any(hits, axis=0))

    hits = near(q, move)
    suspects = cc._move_suspects(q, hh, op[move], built[move], move, straight)
    assert len(hits) and np.isin(hits, suspects).all()
    assert beam is not None or len(suspects) < 0.8 * len(q)  # the moves clear of the part are screened out
    rng = np.random.default_rng(3)
    found = 0
    for scale in (0.05, 0.5):  # degrees a step, in groups of 12 that claim to be straight moves
        walk = q[len(q) // 2] + np.cumsum(rng.normal(0.0, scale, (1200, 6)), axis=0)
        groups = np.arange(len(walk)) // 12 % len(built)
        hits = near(walk, groups)
        suspects = cc._move_suspects(walk, hh[: len(walk)], op[groups], built[groups], groups, straight)
        assert np.isin(hits, suspects).all()
        found += len(hits)
    assert found


@pytest.mark.parametrize("d6", [0.0, 150.0])
def test_the_origins_at_the_flange_are_the_flanges_in_every_configuration(nachi, d6):
    """The DH origins the screening by move treats as rigid with the flange are the flange's position in
    random configurations (FK), and the others are not; a flange offset along the last axis (d6) leaves
    only the flange's own."""
    dh = np.array(nachi.dh, dtype=float)
    dh[5, 0] = d6
    model = replace(nachi, dh=dh)
    cc = CellCollisions(load_cell("paper_cell"), model)
    q = np.random.default_rng(5).uniform(model.joint_limits[:, 0], model.joint_limits[:, 1], (1000, 6))
    flange, o = fk_and_origins(cc._flange, q)
    at = [k for k in range(7) if np.abs(o[:, k] - flange[:, :3, 3]).max() < 1e-6]
    assert cc._at_flange == at == ([4, 5, 6] if d6 == 0.0 else [6])


def test_checking_by_move_finds_what_checking_each_configuration_finds(nachi, monkeypatch):
    """The check of straight moves' samples beside the part, screened a move at a time, gives the first
    collision (the tool into the part as built), the count checked and the smallest clearance of the check
    of every configuration on its own; in one check and in chunks that cut moves apart."""
    cc, q, move, h, built, straight = _beside_the_part(nachi, sample_mm=2.0, beam=None)
    built[:40] = np.minimum(built[:40], 775.0)  # the first 40 moves 5 mm or more above the part as built
    op = np.zeros(len(built), dtype=np.int64)
    args = (q, np.full(len(built), h), op, built, np.zeros(len(q), np.int8))
    alone = cc.check(*args, rows=move)  # no straight flags: every configuration through the broad phase
    for chunk in (collision.CHECK_CHUNK, 37):
        monkeypatch.setattr(collision, "CHECK_CHUNK", chunk)
        screened = cc.check(*args, rows=move, straight=straight)
        assert alone.first is not None and screened.first == alone.first
        assert move[alone.first.index] >= 40 and alone.first.obstacle == "the part as built so far"
        assert screened.checked == alone.checked
        assert (screened.min_clearance_mm, screened.min_clearance_at) == (
            alone.min_clearance_mm,
            alone.min_clearance_at,
        )


def test_screened_check_finds_the_first_collision_of_the_configuration_by_configuration_one(nachi, monkeypatch):
    """A straight descent of the laser into the plate, densely sampled: the screened check's first
    collision, its index and the count checked are those of checking every configuration on its own."""
    cell = load_cell("paper_cell")
    laser = cell.tool("laser")
    held = nachi.with_tool(laser.tcp)
    z = np.linspace(1200.0, 600.0, 4000)
    n = len(z)
    T = pose_matrix(np.column_stack([np.zeros(n), np.full(n, -1600.0), z, np.zeros((n, 2)), np.full(n, 180.0)]))
    Q, ok = ik(held, T)
    q = np.array([Q[i][np.argmax(ok[i])] for i in range(len(T))])
    h = np.full(len(q), laser.h)
    screened = CellCollisions(cell, nachi).check(q, h)
    monkeypatch.setattr(collision, "SCREEN_GROUP", len(q))  # every configuration through FK and the boxes
    alone = CellCollisions(cell, nachi).check(q, h)
    assert screened.first is not None and screened.first == alone.first
    assert screened.checked == alone.checked < len(q)
    assert (screened.min_clearance_mm, screened.min_clearance_at) == (alone.min_clearance_mm, alone.min_clearance_at)
