"""The closed loop (vision.adapt, robohm adapt) against a simulated build (vision.buildsim): the
errors are those of the simulated part, never the planner's own prediction."""

import json

import numpy as np
import pytest
from conftest import cli, ran_copy

from postproc.verify import built_heights
from robot.poses import pose_matrix
from slicing.parametric import block_toolpath
from slicing.toolpath import DEPOSIT, MACHINE, TRAVEL, Toolpath
from vision.adapt import HeightGrid, footprint_grid, layer_moves, plan_layers, top_height_map
from vision.adapt_settings import AdaptSettings
from vision.buildsim import deposit_layer, mill, nominal_material, scan_top

H = 2.0


def _low_half(x, y):
    return np.where(x < 0.0, 0.3, 0.0)


@pytest.fixture(scope="module")
def wall():
    """The adaptive-wall sample's plan: a 200 x 40 x 40 mm wall of 2 mm layers, 10 mm bead, on the plate."""
    path = block_toolpath((200.0, 40.0, 40.0), H, 10.0, 0.3, clearance=10.0, deposit_speed=20.0, travel_speed=100.0)
    placed = path.transformed(pose_matrix([0.0, -1600.0, 735.0, 0.0, 0.0, 0.0])[0], frame="base")
    grid = footprint_grid(placed.points[layer_moves(placed, 0)], 5.0, 5.0)
    top = [float(placed.points[layer_moves(placed, k)][:, 2].mean()) for k in range(20)]
    return placed, grid, top


def _build(wall, layers: int, adapt: bool, seed: int = 0):
    """The simulated top error (nx, ny) mm after `layers` layers, re-planned after every layer or not."""
    nominal, grid, top = wall
    rng = np.random.default_rng(seed)
    z = np.where(grid.inside, top[0] - H, np.nan)
    path, previous = nominal, None
    for k in range(layers):  # one re-plan per layer built
        z = mill(z, grid, path, 5.0) if (path.kind[path.layer == k] == MACHINE).any() else z
        z = deposit_layer(z, grid, path, k, H, _low_half, nominal_material(nominal, k, H))
        if not adapt or k == layers - 1:
            continue
        z_scan, _ = top_height_map(scan_top(z, grid, 4, 0.02, rng), grid)
        loss = np.zeros(z.shape) if previous is None else previous[1] - (z_scan - previous[0])
        plan = plan_layers(nominal, grid, z_scan - top[k], z_scan, loss, np.arange(k + 1, 20), H, AdaptSettings())
        path, previous = plan.path, (z_scan, plan.first_height)
    return z - top[layers - 1]


def test_the_loop_brings_a_biased_build_back_to_nominal(wall):
    """A process 0.3 mm low per layer on half the wall: 3 mm off after 10 layers without the loop,
    within 0.2 mm everywhere with robohm adapt after every layer."""
    open_loop = _build(wall, 10, adapt=False)
    closed = _build(wall, 10, adapt=True)
    print(
        f"\nafter 10 layers: open {np.nanmin(open_loop):+.3f}..{np.nanmax(open_loop):+.3f} mm, "
        f"closed {np.nanmin(closed):+.3f}..{np.nanmax(closed):+.3f} mm"
    )
    assert np.nanmin(open_loop) <= -3.0 + 1e-9
    assert np.nanmax(np.abs(closed)) <= 0.2


def test_height_map_is_the_median_and_fills_gaps(rng):
    inside = np.ones((10, 4), dtype=bool)
    grid = HeightGrid(np.arange(11) * 5.0, np.arange(5) * 5.0, inside)
    z = 700.0 + 0.1 * np.arange(10)[:, None] + np.zeros((10, 4))
    cloud = scan_top(z, grid, 25, 0.02, rng)
    cloud = cloud[~((cloud[:, 0] > 20) & (cloud[:, 0] < 25))]  # column 4 unscanned
    cloud = np.vstack([cloud, [[2.0, 2.0, 900.0]]])  # one stray point: the median ignores it
    got, coverage = top_height_map(cloud, grid)
    assert coverage == pytest.approx(36 / 40)
    seen = np.ones(10, dtype=bool)
    seen[4] = False
    assert np.abs(got[seen] - z[seen]).max() < 0.02
    assert np.allclose(got[4], got[3]) or np.allclose(got[4], got[5])  # filled from a neighbour


def test_a_top_too_high_for_the_window_is_face_milled_first(wall):
    nominal, grid, top = wall
    z_scan = np.where(grid.inside, top[3] + np.where(grid.inside, 0.0, 0.0), np.nan)
    cx = 0.5 * (grid.x_edges[1:] + grid.x_edges[:-1])
    z_scan = z_scan + np.where(cx[:, None] > 50.0, 12.0, -0.5)  # a lump: more than 16 layers x 0.6 mm can take
    plan = plan_layers(
        nominal, grid, z_scan - top[3], z_scan, np.zeros(z_scan.shape), np.arange(4, 20), H, AdaptSettings()
    )
    assert plan.face_z == pytest.approx(top[3] - 0.5)
    assert np.nanmax(np.abs(plan.start_error + 0.5)) < 1e-9  # milled flat: 0.5 mm low everywhere


def test_robohm_adapt_writes_the_remaining_layers_and_refuses_bad_scans(tmp_path, capsys, wall, sample_run):
    job = ran_copy(sample_run("adaptive-wall"), tmp_path)
    nominal, grid, top = wall
    z = deposit_layer(
        np.where(grid.inside, top[0] - H, np.nan), grid, nominal, 0, H, _low_half, nominal_material(nominal, 0, H)
    )
    scan = scan_top(z, grid, 4, 0.02, np.random.default_rng(1))
    good = tmp_path / "scan.xyz"
    np.savetxt(good, scan)
    code, _, err = cli(capsys, "adapt", job, "--scan", good, "--after-layer", "0")
    assert code == 0, err
    out = job / "out" / "adapt-0"
    record = json.loads((out / "adapt.json").read_text())
    assert record["layers"] == [1, 19] and record["error_mm"]["min"] < -0.25 and "PASSED" in record["verification"]
    assert (out / "programs" / "SC300F-01-A.200").is_file() and (out / "figures" / "height_error.png").is_file()
    cases = {
        "elsewhere": (scan + [1000.0, 0.0, 0.0], "0", "covers 0 % of layer 0's top"),
        "frame": (scan - [0.0, 0.0, 735.0], "0", "is the scan in the robot's base frame"),
        "beyond": (scan, "25", "--after-layer 25: the plan's layers are 0..19"),
    }
    for name, (points, k, text) in cases.items():
        f = tmp_path / f"{name}.xyz"
        np.savetxt(f, points)
        code, _, err = cli(capsys, "adapt", job, "--scan", f, "--after-layer", k)
        assert code == 2 and text in err and len(err.strip().splitlines()) == 1, (name, err)
        assert not (job / "out" / f"adapt-{k}").exists() or k == "0"
    assert json.loads((out / "adapt.json").read_text()) == record  # the good step's output untouched
    # a lump too high for the window: face milled first, with the cell's spindle, and verified
    cx = 0.5 * (grid.x_edges[1:] + grid.x_edges[:-1])
    lump = np.where(grid.inside, top[0] + np.where(cx[:, None] > 50.0, 12.0, -0.5), np.nan)
    f = tmp_path / "lump.xyz"
    np.savetxt(f, scan_top(lump, grid, 4, 0.02, np.random.default_rng(2)))
    code, _, err = cli(capsys, "adapt", job, "--scan", f, "--after-layer", "0")
    assert code == 0, err
    milled = json.loads((out / "adapt.json").read_text())
    assert milled["face_mill_z_mm"] == pytest.approx(top[0] - 0.5, abs=0.05) and milled["machining_moves"] > 0
    assert "PASSED" in milled["verification"]
    # robohm run accepts the folder adapt wrote into, and a new plan drops the adapted steps
    code, _, err = cli(capsys, "run", job, "--set", "post.program_number=30")
    assert code == 0, err
    assert not (job / "out" / "adapt-0").exists() and (job / "out" / "programs" / "SC300F-01-A.030").is_file()


def test_built_heights_of_a_path_on_a_part_already_standing():
    """robohm adapt's layers start on the part as scanned: the first layer stands on
    built_height_mm, later ones on the highest of what came before, machining on the scanned top."""
    z = np.array([0.0, 10.0, 10.0, 12.0, 12.0, 14.0])
    pts = np.column_stack([np.zeros(6), np.arange(6.0), z])
    kind = np.array([TRAVEL, MACHINE, DEPOSIT, DEPOSIT, DEPOSIT, DEPOSIT])
    layer = np.array([4, 4, 4, 5, 5, 6])
    path = Toolpath(pts, np.tile([0.0, 0.0, 1.0], (6, 1)), kind, layer, np.ones(6), "base", {})
    op, before = built_heights(path)
    assert np.array_equal(op, np.zeros(6))
    assert np.all(before == np.inf)  # without the meta: an operation that machines has its piece whole
    stood = Toolpath(pts, path.axis, kind, layer, path.speed, "base", {"built_height_mm": 11.0})
    _, before = built_heights(stood)
    # the face cut at 10 comes first: the stock stands at 11 for it, the layers after it start on the cut
    assert before.tolist() == [10.0, 11.0, 10.0, 10.0, 10.0, 12.0]
    unmilled = Toolpath(pts[2:], path.axis[2:], kind[2:], layer[2:], path.speed[2:], "base", {"built_height_mm": 11.0})
    assert built_heights(unmilled)[1].tolist() == [11.0, 11.0, 11.0, 12.0]
