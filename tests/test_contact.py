"""The tool's working end and robohm's own program rules: what PASSED covers (issue 30).

Tool bodies reach the TCP; only the working end touches, only while it works, only what it works
on; fixtures that cut the part or sit in the tool's way are planning failures; the rules robohm's
own programs keep are enforced on any program read back. Every program here is written by robohm,
then edited the way the break describes.
"""

import json
import re
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh
from test_bad_inputs import TINY, cli

from pipeline.celltools import cell_checks, path_tools
from pipeline.run import run_job
from postproc import fixtures
from postproc import verify as verify_module
from postproc.nachi import program_texts
from postproc.nachi_parse import scan_moves
from postproc.settings import NachiSettings, VerifySettings
from postproc.travel import lift_travels
from postproc.verify import verify
from robot import collision
from robot.cell import cell_from_mapping, load_cell
from robot.collision import BEAD, NO_WORK, CellCollisions
from robot.exceptions import InputError
from robot.kinematics import ik
from robot.poses import pose_matrix
from robot.toolbody import CONE_SIDES
from slicing.parametric import block_toolpath
from slicing.toolpath import DEPOSIT, MACHINE, TRAVEL, Toolpath

ROOT = Path(__file__).resolve().parents[1]
PAPER_CELL = (ROOT / "robot" / "cells" / "paper_cell.toml").read_text()
PLATE = 735.0


def _cell(tmp_path: Path, text: str, name: str = "cell.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _job(tmp_path: Path, cell_text: str, job_text: str, name: str = "job") -> Path:
    job = tmp_path / name
    job.mkdir()
    (job / "cell.toml").write_text(cell_text)
    (job / "job.toml").write_text(job_text + '[cell]\nfile = "cell.toml"\n')
    return job


def _solve(model, T: np.ndarray) -> np.ndarray:
    """One IK solution (inside the limits) per pose (N,4,4)."""
    Q, ok = ik(model, T)
    assert ok.any(axis=1).all()
    return np.array([Q[i][np.argmax(ok[i])] for i in range(len(T))])


def _programs(nachi, cell, path: Toolpath, tool: str = "extruder", **settings) -> dict[str, str]:
    """The programs robohm writes for a robot-frame path in the cell (verified as written)."""
    vs = VerifySettings(**cell_checks(cell, nachi))
    texts, report, _ = program_texts(
        nachi,
        path,
        NachiSettings(**settings),
        verify_settings=vs,
        tools=path_tools(cell, path, tool if len(set(path.kind[path.kind != TRAVEL])) == 1 else None),
        change=cell.tool_change,
    )
    assert report.verdict == "PASSED", report.summary()
    return texts


def _verify(nachi, cell, texts: dict[str, str]):
    return verify(
        [scan_moves(t, n) for n, t in texts.items()], nachi, settings=VerifySettings(**cell_checks(cell, nachi))
    )


def _small_block(z: float = PLATE, size=(20, 20, 2), layer: float = 1.0, track: float = 4.0) -> Toolpath:
    return block_toolpath(size, layer, track).transformed(pose_matrix([0, -1600, z, 0, 0, 0])[0], frame="base")


# ---- tools to the tip -------------------------------------------------------------------------------


def test_the_paper_cells_tools_reach_their_tcps_with_a_working_end():
    cell = load_cell("paper_cell")
    for tool in cell.tools.values():
        a = tool.tcp[:3, 2]
        far = max(s.support(a) for s in tool.body)
        assert abs(far - tool.tcp[:3, 3] @ a) < 1e-9, tool.name
        assert tool.working_end and tool.working_end[-1] is tool.body[-1]
    assert [s.name for s in cell.tool("spindle").body] == ["nose", "collet", "cutter shank", "cutter"]
    assert any("provisional" in p or "estimated" in p for p in cell.provisional)


@pytest.mark.parametrize(
    "body, message",
    [
        ('{ shape = "cylinder", radius = 150, length = 215 }', "stops 20.0 mm short of the TCP"),
        ('{ shape = "cylinder", radius = 150, length = 250 }', "sticks out 15.0 mm past the TCP"),
        (
            '[{ name = "barrel", radius = 150, length = 200 }, { name = "nozzle", shape = "cone", radius = 20, '
            "length = 20, z = 215 }]",
            "gap at z 200.0..215.0 mm between 'barrel' and 'nozzle'",
        ),
        (
            '[{ name = "barrel", radius = 150, length = 215, z = 5 }, { name = "tip", radius = 9, length = 15 }]',
            "starts 5.0",
        ),
        (
            '[{ name = "barrel", radius = 150, length = 235 }, { name = "nozzle", shape = "cone", radius = 20, '
            "length = 20, xyz = [60, 0, 215], working = true }]",
            "lies 44.8 mm from its working end",
        ),
    ],
)
def test_a_body_that_does_not_reach_the_tcp_is_refused(tmp_path, body, message):
    start = PAPER_CELL.index("com_mm = [0, 0, 107.5]")  # the extruder's centre of mass and body
    end = PAPER_CELL.index("\n]\n", start) + 3
    text = PAPER_CELL[:start] + f"body = {body}\n" + PAPER_CELL[end:]
    with pytest.raises(InputError, match=re.escape(message)) as err:
        load_cell(_cell(tmp_path, text))
    assert "'extruder'" in str(err.value) and str(tmp_path) in str(err.value)


def test_two_tools_on_one_enable_output_and_a_home_pose_beyond_the_limits(tmp_path, capsys, nachi):
    wired = PAPER_CELL.replace("output = 13", "output = 11")  # the laser on the extruder's output
    with pytest.raises(InputError, match="'extruder' and 'laser' both switch on output 11"):
        load_cell(_cell(tmp_path, wired))
    far = PAPER_CELL.replace("home_deg = [0, 90, 0, 0, -90, 0]", "home_deg = [0, 200, 0, 0, -90, 0]")
    cell = load_cell(_cell(tmp_path, far, "far.toml"))  # the file alone is sound: the robot's limits decide
    with pytest.raises(InputError, match=r"home_deg J2 = 200 deg lies outside .* limits"):
        cell_checks(cell, nachi)
    # a program without any tool change is still refused on that cell: the cell is checked whole
    texts = _programs(nachi, load_cell("paper_cell"), _small_block(PLATE))
    (tmp_path / "p").mkdir()
    for name, text in texts.items():
        (tmp_path / "p" / name).write_bytes(text.encode())
    code, _, err = cli(capsys, "verify", *sorted((tmp_path / "p").iterdir()), "--cell", tmp_path / "far.toml")
    assert code == 2 and "home_deg J2" in err
    job = _job(tmp_path, far, TINY)
    code, _, err = cli(capsys, "run", job)
    assert code == 2 and "home_deg J2 = 200" in err and not (job / "out").exists()


# ---- contact rules ------------------------------------------------------------------------------------


def test_nozzle_against_a_box_depth_is_analytic(nachi):
    """A tilted laser nozzle (a frustum whose tip circle has radius r) with its TCP d under a box's top:
    it must back off (d + r sin t) / cos t along its axis; the lowest point of the tip circle decides."""
    text = PAPER_CELL + '\n[[fixture]]\nname = "block"\nxyz = [0, -1600, 800]\nsize = [400, 400, 100]\n'
    cell = cell_from_mapping(tomllib.loads(text), "mem")
    laser = cell.tool("laser")
    tip = laser.working_end[0].tip_radius
    held = nachi.with_tool(laser.tcp)
    cc = CellCollisions(cell, replace(nachi, link_radius=None))  # the tool alone
    for tilt in (0.0, 20.0, 35.0):
        for d in (0.5, 3.0):
            T = pose_matrix([[0, -1600, 850 - d, 0, 180 - tilt, 0]])  # Ry turns the tool axis off vertical
            q = _solve(held, T)
            hit = cc.check(q, np.array([laser.h])).first
            expected = (d + tip * np.sin(np.radians(tilt))) / np.cos(np.radians(tilt))
            assert hit is not None and hit.robot_part == "laser nozzle" and hit.obstacle == "block"
            # the hull fcl tests circumscribes the circle (1/cos(pi/32) of its radius): a hair deeper at most
            slack = tip * (1 / np.cos(np.pi / CONE_SIDES) - 1) + collision.RETRACT_TOLERANCE_MM
            assert expected - 1e-9 <= hit.depth_mm <= expected + slack + 1e-9, (tilt, d, hit.depth_mm, expected)
        T = pose_matrix([[0, -1600, 850.5, 0, 180 - tilt, 0]])  # 0.5 mm above the top: clear (a tilt of 35 deg
        # lowers the tip circle by 2 sin 35 = 1.1 mm: only the untilted nozzle clears at 0.5 mm)
        clear = cc.check(_solve(held, T), np.array([laser.h])).first
        assert (clear is None) == (tip * np.sin(np.radians(tilt)) < 0.5)


def test_only_the_working_end_touches_only_while_it_works(nachi):
    """The nozzle pressed 0.03 mm into the plate: allowed under a first layer while depositing, a
    collision while travelling; the same press into a fixture is a collision even while depositing."""
    cell = load_cell("paper_cell")
    ext = cell.tool("extruder")
    held = nachi.with_tool(ext.tcp)
    q = _solve(held, pose_matrix([[0, -1600, PLATE - 0.03, 0, 0, 180]]))
    cc = CellCollisions(cell, nachi)
    assert cc.check(q, np.array([ext.h]), work=np.array([BEAD])).first is None
    hit = cc.check(q, np.array([ext.h]), work=np.array([NO_WORK])).first
    assert hit is not None and hit.robot_part == "extruder nozzle" and hit.obstacle == "table"
    text = PAPER_CELL + '\n[[fixture]]\nname = "clamp"\nxyz = [0, -1600, 760]\nsize = [60, 60, 50]\n'
    clamp = CellCollisions(cell_from_mapping(tomllib.loads(text), "mem"), nachi)
    q2 = _solve(held, pose_matrix([[0, -1600, 785 - 0.03, 0, 0, 180]]))  # on the clamp's top
    hit = clamp.check(q2, np.array([ext.h]), work=np.array([BEAD])).first
    assert hit is not None and hit.obstacle == "clamp"


def test_the_tcp_one_mm_under_the_plate_fails(nachi):
    cell = load_cell("paper_cell")
    texts = _programs(nachi, cell, _small_block(PLATE))
    ((name, text),) = texts.items()
    lines = text.split("\r\n")
    k = next(i for i, ln in enumerate(lines) if ",M1X,L,(" in ln)
    values = re.search(r"\(([^)]*)\)", lines[k]).group(1).split(",")
    values[2] = f"{PLATE - 1:.3f}"  # the TCP 1 mm under the build plate
    lines[k] = re.sub(r"\([^)]*\)", "(" + ",".join(values) + ")", lines[k], count=1)
    report = _verify(nachi, cell, {name: "\r\n".join(lines)})
    assert report.verdict == "FAILED"
    first = report.problems[0]
    assert first.line == k + 1 and "extruder nozzle collides with table" in first.reason, report.summary()
    assert re.search(r"\(1\.0\d mm deep\)", first.reason)


CLAMP = '\n[[fixture]]\nname = "clamp"\nxyz = [{x}, -1600, {z}]\nsize = [30, 200, 4]\n'
TOWER = """[job]
name = "tower"
[model]
block_mm = [20, 20, 12]
[process]
layer_height_mm = 2
track_width_mm = 4
tool = "laser"
[placement]
transform = [0, -1600, 735, 0, 0, 0]
"""


@pytest.mark.parametrize(
    "x, z, code, words",
    [
        (0, 740, 3, "fixture 'clamp' overlaps the part"),  # a plate through the first layers
        (0, 750, 3, "the tool's body runs into 'clamp'"),  # above the part, where the nozzle works
        (55, 740, 0, None),  # the same plate 30 mm clear of the part (and its path)
    ],
)
def test_a_clamp_through_the_part_or_in_the_nozzle_zone_is_refused(tmp_path, capsys, nachi, x, z, code, words):
    """The part (20 mm block, 2 mm layers, top at 747) with a 4 mm clamp plate across it at z 738..742, or at
    z 748..752 above it (where the laser's 60 mm nozzle passes), is a planning failure naming the clamp and
    layers; moved 30 mm clear it passes. Programs written without the clamp fail verification with it."""
    job = _job(tmp_path, PAPER_CELL + CLAMP.format(x=x, z=z), TOWER)
    got, out, err = cli(capsys, "run", job)
    assert got == code, err
    if code:
        assert words in err and "layer" in err and not (job / "out").exists()
        assert words in (job / "out.failed" / "problems.txt").read_text()
        clean = _job(tmp_path, PAPER_CELL, TOWER, name="clean")
        assert run_job(clean).code == 0
        programs = sorted((clean / "out" / "programs").glob("*-A.*"))
        cell = load_cell(job / "cell.toml")
        report = verify(programs, nachi, settings=VerifySettings(**cell_checks(cell, nachi)))
        assert report.verdict == "FAILED" and "laser nozzle collides with clamp" in report.problems[0].reason
    else:
        assert "PASSED" in out


def test_the_tool_sweep_in_pieces_names_what_the_whole_sweep_names(tmp_path, capsys, monkeypatch):
    """The tool's body swept against the clamp a few moves at a time (postproc.fixtures.SWEEP_MOVES)
    refuses the job with the same words, layers and path points as one sweep over every move."""
    job = _job(tmp_path, PAPER_CELL + CLAMP.format(x=0, z=750), TOWER)
    errors = []
    for moves in (fixtures.SWEEP_MOVES, 7):
        monkeypatch.setattr(fixtures, "SWEEP_MOVES", moves)
        got, _, err = cli(capsys, "run", job, "--no-cache")
        errors.append((got, (job / "out.failed" / "problems.txt").read_text()))
    assert errors[0] == errors[1] and errors[0][0] == 3 and "runs into 'clamp'" in errors[0][1]


# ---- robohm's own rules on any program ----------------------------------------------------------------


def _edited(texts: dict[str, str], name: str, edit) -> dict[str, str]:
    out = dict(texts)
    lines = out[name].split("\r\n")
    out[name] = "\r\n".join(edit(lines))
    return out


def test_first_moves_chunks_and_circles(nachi):
    cell = load_cell("paper_cell")
    texts = _programs(nachi, cell, _small_block(PLATE, (40, 40, 4)), chunk_steps=40)
    assert len(texts) >= 3  # a main program calling chunks
    assert _verify(nachi, cell, texts).verdict == "PASSED"
    names = sorted(texts)
    chunk = names[2]

    def drop_opening(lines):  # the chunk's restart move (a joint move) taken out: it opens linear
        k = next(i for i, ln in enumerate(lines) if ",M1J,P," in ln)
        return lines[:k] + lines[k + 1 :]

    report = _verify(nachi, cell, _edited(texts, chunk, drop_opening))
    assert report.verdict == "FAILED"
    assert any(p.program == chunk and "opens with a L move" in p.reason for p in report.problems)
    one = _programs(nachi, cell, _small_block(PLATE))
    ((name, _),) = one.items()
    report = _verify(nachi, cell, _edited(one, name, drop_opening))  # the program's first move linear
    assert report.verdict == "FAILED" and "opens with a L move" in report.problems[0].reason

    def c1_alone(lines):
        k = [i for i, ln in enumerate(lines) if ",M1X,L," in ln][5]
        lines[k] = lines[k].replace(",M1X,L,", ",M1X,C1,")
        return lines

    report = _verify(nachi, cell, _edited(one, name, c1_alone))
    assert report.verdict == "FAILED" and any("must be followed by its C2" in p.reason for p in report.problems)


def test_a_tool_change_needs_the_home_pose_and_the_confirm(nachi):
    """A path that deposits, then machines: extruder H=1, then spindle H=4, through the tool change. Without
    the operator's WAITI the switch is a break, named at the line of the first move on the new tool."""
    cell = load_cell("paper_cell")
    p = _small_block(PLATE + 20.0, (20, 20, 2))
    kind = p.kind.copy()
    half = kind[len(kind) // 2 :]
    half[half == DEPOSIT] = MACHINE
    path = Toolpath(p.points, p.axis, kind, p.layer, p.speed, frame="base", meta=p.meta)
    vs = VerifySettings(**cell_checks(cell, nachi))
    tools = {DEPOSIT: path_tools(cell, p, "extruder")[DEPOSIT], MACHINE: path_tools(cell, p, "spindle")[DEPOSIT]}
    texts, report, _ = program_texts(nachi, path, verify_settings=vs, tools=tools, change=cell.tool_change)
    assert report.verdict == "PASSED" and "WAITI I20" in next(iter(texts.values()))
    ((name, text),) = texts.items()
    lines = text.split("\r\n")
    k = lines.index("WAITI I20")
    report = _verify(nachi, cell, {name: "\r\n".join(lines[:k] + lines[k + 1 :])})
    assert report.verdict == "FAILED"
    (problem,) = [p for p in report.problems if "H=1 to H=4" in p.reason]
    assert "without the operator's confirm, WAITI I20" in problem.reason and problem.line > k
    # the switch away from home: the move home taken out as well
    j = max(i for i in range(k) if ",M1J,P,(0.000,90.000,0.000,0.000,-90.000,0.000)" in lines[i])
    report = _verify(nachi, cell, {name: "\r\n".join(lines[:j] + lines[j + 1 : k] + lines[k + 1 :])})
    assert any("away from the tool change's home pose" in p.reason for p in report.problems)


# ---- travel that clears -------------------------------------------------------------------------------


def _box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)


def test_travel_between_two_towers_lifts_over_the_built_one():
    """Tower A (40 mm tall) is built whole, then tower B beside it (an operation each): the straight travel
    from A's top down to B's base cuts through A; lifted, every travel passes at least the clearance above it."""
    a = block_toolpath((30, 30, 40), 4.0, 6.0).transformed(pose_matrix([0, -1600, PLATE, 0, 0, 0])[0], "base")
    b = block_toolpath((30, 30, 8), 4.0, 6.0).transformed(pose_matrix([60, -1600, PLATE, 0, 0, 0])[0], "base")
    b = Toolpath(b.points, b.axis, b.kind, b.layer + int(a.layer.max()) + 1, b.speed, "base", b.meta, b.width)
    path = Toolpath.concatenate([a, b])
    lo, hi = np.array([-15.0, -1615.0, PLATE]), np.array([15.0, -1585.0, PLATE + 40.0])  # tower A
    start_b = len(a)

    def travel_samples(p: Toolpath, first: int, last: int) -> np.ndarray:
        """Points along the moves from point `first` to point `last` (dense)."""
        i = np.arange(first + 1, last + 1)
        t = np.linspace(0.0, 1.0, 200)[None, :, None]
        return (p.points[i - 1][:, None] + t * (p.points[i] - p.points[i - 1])[:, None]).reshape(-1, 3)

    # from A's last lift (5 mm over its last bead) to B's first lift (5 mm over B's first layer)
    straight = travel_samples(path, start_b - 1, start_b)
    assert (_box_distance(straight, lo, hi) == 0).any()  # the straight move passes through tower A
    cell = load_cell("paper_cell")
    lifted, count = lift_travels(path, cell, {DEPOSIT: cell.tool("laser")}, 10.0)
    assert count >= 1 and len(lifted) > len(path)
    after = np.flatnonzero(np.all(lifted.points == path.points[start_b - 1], axis=1))[0]
    arrive = np.flatnonzero(np.all(lifted.points == path.points[start_b], axis=1))[0]
    assert arrive == after + 3  # up over A's lift, across, down onto B's lift
    up, over = lifted.points[after + 1], lifted.points[after + 2]
    assert np.allclose(up[:2], path.points[start_b - 1, :2]) and np.allclose(over[:2], path.points[start_b, :2])
    # the move across passes at least the clearance over tower A, the legs up and down are vertical
    assert _box_distance(travel_samples(lifted, after + 1, after + 2), lo, hi).min() >= 10.0 - 1e-6
    assert np.isclose(up[2], over[2]) and up[2] >= hi[2] + 10.0 - 1e-6
    work = lifted.kind != TRAVEL
    assert np.array_equal(lifted.points[work], path.points[path.kind != TRAVEL])  # the work is untouched
    again, none = lift_travels(lifted, cell, {DEPOSIT: cell.tool("laser")}, 10.0)
    assert none == 0 and len(again) == len(lifted)


def test_a_planar_job_keeps_its_travels(nachi):
    """In-layer travels already pass the clearance above what stands: nothing is lifted."""
    cell = load_cell("paper_cell")
    path = _small_block(PLATE, (40, 40, 6), 2.0, 4.0)
    same, count = lift_travels(path, cell, {DEPOSIT: cell.tool("extruder")}, 5.0)
    assert count == 0 and same is path


# ---- placement that verifies --------------------------------------------------------------------------


SEARCH = """[job]
name = "searched"
[model]
block_mm = [40, 40, 4]
[process]
layer_height_mm = 2
track_width_mm = 4
tool = "laser"
[placement]
region = [-300, 300, -1700, -1500, 735, 735]
step_mm = 300
angles_deg = [0]
"""


def test_the_search_refuses_a_candidate_that_collides_and_names_it_when_none_is_left(tmp_path, capsys):
    job = _job(tmp_path, PAPER_CELL, SEARCH)
    assert run_job(job).code == 0
    first = np.asarray(json.loads((job / "out" / "placement.json").read_text())["T_base_part"])
    x, y = first[0, 3], first[1, 3]
    keepout = f'\n[[keepout]]\nname = "guard"\nxyz = [{x}, {y}, 760]\nsize = [60, 60, 50]\n'
    moved = _job(tmp_path, PAPER_CELL + keepout, SEARCH, name="moved")
    r = run_job(moved)
    assert r.code == 0, r.message
    placed = json.loads((moved / "out" / "placement.json").read_text())
    assert not np.allclose(np.asarray(placed["T_base_part"])[:2, 3], [x, y])
    assert "refused" in placed["how"] and "guard" in placed["how"]
    wall = '\n[[keepout]]\nname = "guard"\nxyz = [0, -1600, 760]\nsize = [1200, 600, 50]\n'
    blocked = _job(tmp_path, PAPER_CELL + wall, SEARCH, name="blocked")
    code, _, err = cli(capsys, "run", blocked)
    assert code == 3 and "no placement in the search region is clear of the cell" in err and "guard" in err


def test_an_l_bracket_is_planned_multi_axis_and_placed_or_refused_with_the_reason(tmp_path, capsys):
    """An L-shaped bracket whose arm overhangs (the project builds it): multi-axis, searched on the paper
    cell. It is either placed where it verifies, or refused (exit 3) naming the best candidate and its fault."""
    foot = trimesh.creation.box([60, 40, 20], pose_matrix([0, 0, 10, 0, 0, 0])[0])
    post = trimesh.creation.box([20, 40, 80], pose_matrix([-20, 0, 60, 0, 0, 0])[0])
    arm = trimesh.creation.box([60, 40, 16], pose_matrix([10, 0, 92, 0, 0, 0])[0])  # hangs over the foot
    bracket = trimesh.boolean.union([foot, post, arm], engine="manifold")
    job = tmp_path / "bracket"
    job.mkdir()
    bracket.export(job / "bracket.stl")
    (job / "job.toml").write_text(
        '[model]\nfile = "bracket.stl"\nmulti_axis = true\n[process]\ntool = "laser"\nlayer_height_mm = 8\n'
        "track_width_mm = 10\nclearance_mm = 60\n[placement]\nstep_mm = 200\n"
    )
    code, out, err = cli(capsys, "run", job)
    assert code in (0, 3), err
    if code == 0:
        assert "PASSED" in out
    else:  # refused: no placement clear of the cell, or a path that meets the part wherever it stands
        clear = "no placement in the search region" in err and ("collides" in err or "comes within" in err)
        assert clear or "wherever the part is placed" in err, err


@pytest.mark.parametrize("case", ["passes", "the nozzle under the plate", "a move out of reach", "no plan"])
def test_samples_checked_as_they_are_solved_find_what_the_joined_samples_find(nachi, monkeypatch, case):
    """The collision check fed piece by piece while the runs are solved (postproc.sample_check) gives the
    report of one check over every sample joined: the verdict, every problem, the configurations
    checked, the smallest clearance and where, and what is not verified; in runs cut into pieces of 7
    moves and checks of 5 configurations. Where a run fails the clearance may be measured on fewer of
    the spread samples, so there only the findings are compared."""
    cell = load_cell("paper_cell")
    path = _small_block(PLATE, size=(20, 20, 3))
    texts = _programs(nachi, cell, path)
    ((name, text),) = texts.items()
    lines = text.split("\r\n")
    moves = [i for i, ln in enumerate(lines) if ",M1X,L,(" in ln]
    if case in ("the nozzle under the plate", "a move out of reach"):
        k = moves[len(moves) // 2]
        values = re.search(r"\(([^)]*)\)", lines[k]).group(1).split(",")
        values[2 if case == "the nozzle under the plate" else 0] = f"{PLATE - 1:.3f}" if values else ""
        if case == "a move out of reach":
            values[0] = "4000.000"
        lines[k] = re.sub(r"\([^)]*\)", "(" + ",".join(values) + ")", lines[k], count=1)
    box = trimesh.creation.box((20, 20, 3))
    box.apply_translation([0, -1600, PLATE + 1.5])
    vs = VerifySettings(**cell_checks(cell, nachi, [(box, np.array([0.0, 0.0, 1.0]))], [("deposit", 0)]))
    vs = replace(vs, sample_mm=0.5)  # thousands of samples: the clearance is measured on a spread of them
    monkeypatch.setattr(verify_module, "RUN_PIECE", 7)
    monkeypatch.setattr(collision, "CHECK_CHUNK", 5)
    reports = []
    for streamed in (True, False):
        monkeypatch.setattr(verify_module, "STREAM_SAMPLES", streamed)
        table = scan_moves("\r\n".join(lines), name)
        reports.append(verify([table], nachi, planned=None if case == "no plan" else path, settings=vs))
    a, b = reports
    assert a.verdict == b.verdict == ("PASSED" if case == "passes" else "FAILED" if case != "no plan" else a.verdict)
    assert [str(p) for p in a.problems] == [str(p) for p in b.problems]
    assert [str(p) for p in a.unverified] == [str(p) for p in b.unverified]
    if case != "a move out of reach":
        assert a.summary() == b.summary() and a.collision_checks == b.collision_checks > 30
    if case == "passes":
        assert a.collision_checks > 2 * collision.CLEARANCE_SAMPLES
        assert (a.min_clearance_mm, a.clearance_where) == (b.min_clearance_mm, b.clearance_where)
    if case == "the nozzle under the plate":
        assert "extruder nozzle collides with table" in a.problems[0].reason
    if case == "no plan":
        assert a.verdict == "NOT VERIFIED" and "no planned path" in str(a.unverified[0])
