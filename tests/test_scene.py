"""The cell scene the viewer, the report's picture and cell.glb are drawn from: the robot's bodies
where FK puts them, the path's polylines move for move, a dense part simplified but the same shape."""

import json
import struct
from dataclasses import replace

import numpy as np
import trimesh

from pipeline.report.scene import (
    _SIDES,
    MAX_PART_FACES,
    ROBOT_COLOUR,
    TOOL_COLOUR,
    arm_bodies,
    cell_glb,
    cell_scene,
    every_nth_layer,
    path_polylines,
    polyline_points,
)
from robot.cell import load_cell
from robot.kinematics import dh_frames, fk, jacobian, joint_origins
from slicing.toolpath import DEPOSIT, TRAVEL, Toolpath


def test_the_arm_is_solids_along_its_joint_axes_and_dh_offsets_and_the_tool_reaches_the_tcp(nachi, rng):
    tool = load_cell("paper_cell").tool("extruder")
    q = rng.uniform(-60, 60, (3, 6))
    arm = arm_bodies(nachi, tool)
    v = arm.posed(dh_frames(nachi, q))
    per = 2 * _SIDES + 2  # each cylinder: two rings and two cap centres (its last two vertices)
    n_cyl = arm.tool_vertex_from // per
    caps = v[:, : n_cyl * per].reshape(3, n_cyl, per, 3)[:, :, 2 * _SIDES :]  # (K, cylinders, 2, 3)
    colour = arm.colours[: arm.tool_from].reshape(n_cyl, -1)[:, 0]
    links = caps[:, colour == ROBOT_COLOUR]
    o = joint_origins(nachi, q)
    axes = np.swapaxes(jacobian(nachi, q, frame="world")[:, 3:, :], 1, 2)  # (K,6,3): joint i's axis
    ends = links.reshape(3, -1, 3)
    for k in range(3):  # every DH origin is an end of a link solid (the chain is drawn joint to joint)
        gap = np.linalg.norm(ends[k][:, None] - o[k][None], axis=2).min(axis=0)
        assert np.all(gap < 1e-6), gap
    # each link solid runs along its joint's axis (the offset d) or across it (the length a along x)
    seg = links[:, :, 1] - links[:, :, 0]
    unit = seg / np.linalg.norm(seg, axis=2, keepdims=True)
    along = np.abs(np.einsum("kci,kji->kcj", unit, axes))  # against every joint axis
    dh = nachi.dh_rad
    expected = [(i, L) for i in range(6) for L in (abs(dh[i, 0]), abs(dh[i, 1])) if L > 1e-6]
    lengths = np.linalg.norm(seg[0], axis=1)
    assert np.allclose(sorted(lengths), sorted(L for _, L in expected), atol=1e-6)
    for c, L in enumerate(lengths):  # the d offsets lie along their joint's axis, the a lengths across it
        i = next(i for i, m in expected if abs(m - L) < 1e-6)
        cos = along[:, c, i]
        assert np.all((cos > 1 - 1e-9) | (cos < 1e-9)), (c, cos)
    # the tool's body reaches from the flange to the TCP: its far end along the tool's z is the TCP
    flange = fk(nachi.with_tool(np.eye(4)), q)
    tcp = fk(nachi.with_tool(tool.tcp), q)[:, :3, 3]
    body = v[:, arm.tool_vertex_from :] - flange[:, None, :3, 3]
    reach = np.einsum("kni,ki->kn", body, flange[:, :3, 2])
    assert np.allclose(reach.min(axis=1), 0.0, atol=1e-6)
    assert np.allclose(reach.max(axis=1), np.einsum("ki,ki->k", tcp - flange[:, :3, 3], flange[:, :3, 2]), atol=1e-6)
    assert np.all(arm.colours[arm.tool_from :] == TOOL_COLOUR) and arm.faces.max() < v.shape[1]
    # a link without a collision radius is drawn thin, not left out
    thin = arm_bodies(replace(nachi, link_radius=None), None)
    assert len(thin.faces) == arm.tool_from


def test_path_polylines_hold_each_move_of_the_kind_once():
    pts = np.column_stack([np.arange(9.0), np.zeros(9), np.zeros(9)])
    kind = np.array([TRAVEL, DEPOSIT, DEPOSIT, TRAVEL, TRAVEL, DEPOSIT, DEPOSIT, DEPOSIT, TRAVEL])
    path = Toolpath(pts, np.tile([0, 0, 1.0], (9, 1)), kind, np.zeros(9, int), np.full(9, 10.0), frame="base")
    line = path_polylines(path, np.arange(9), DEPOSIT)
    segs = {(a[0], b[0]) for a, b in zip(line[:-1], line[1:]) if np.isfinite(a).all() and np.isfinite(b).all()}
    expected = {(i - 1.0, float(i)) for i in range(1, 9) if kind[i] == DEPOSIT}  # move i-1 -> i has point i's kind
    assert segs == expected


def test_each_polyline_row_knows_the_path_point_it_reaches(rng):
    """What the viewer's timeline builds on: every drawn row is its point's position, and the points
    never go back along the rows (so "built up to point i" is a prefix of the rows)."""
    n = 200
    kind = rng.choice([TRAVEL, DEPOSIT], n)
    pts = rng.normal(size=(n, 3))
    path = Toolpath(pts, np.tile([0, 0, 1.0], (n, 1)), kind, np.zeros(n, int), np.full(n, 10.0), frame="base")
    drawn = np.sort(rng.choice(n, 150, replace=False))
    line, point = polyline_points(path, drawn, DEPOSIT)
    assert np.array_equal(line, path_polylines(path, drawn, DEPOSIT), equal_nan=True)
    finite = np.isfinite(line[:, 0])
    assert np.allclose(line[finite], pts[point[finite]]) and np.all(np.diff(point) >= 0)


def test_a_dense_part_is_simplified_for_the_view(nachi):
    part = trimesh.creation.icosphere(subdivisions=6, radius=100.0)  # 81,920 triangles
    part.apply_translation([0, -1600, 900])
    scene = cell_scene("t", load_cell("paper_cell"), nachi, np.zeros((1, 6)), None, part, None)
    (shown,) = [m for m in scene.meshes if m.name == "part"]
    assert len(shown.faces) <= MAX_PART_FACES and any("simplified" in n for n in scene.notes)
    simple = trimesh.Trimesh(shown.vertices, shown.faces)
    assert abs(simple.area - part.area) < 0.01 * part.area
    assert np.allclose(simple.bounds, part.bounds, atol=1.0)


def test_a_dense_path_is_drawn_as_whole_layers_evenly_within_the_limit(rng):
    """every_nth_layer: of 400 layers of uneven sizes, whole layers every n-th (n the least that keeps the
    count within about the limit), in their order; a path within the limit is all drawn."""
    sizes = rng.integers(50, 150, 400)
    layer = np.repeat(np.arange(400), sizes)
    n = len(layer)
    path = Toolpath(rng.normal(size=(n, 3)), np.tile([0, 0, 1.0], (n, 1)), np.full(n, DEPOSIT), layer, np.ones(n))
    limit = n // 7
    kept, step = every_nth_layer(path, np.arange(n), limit)
    assert step == int(np.ceil(n / limit)) and len(kept) < 1.2 * limit
    assert np.array_equal(np.unique(layer[kept]), np.arange(0, 400, step))
    assert np.array_equal(kept, np.flatnonzero(layer % step == 0))  # each kept layer whole, in order
    small, one = every_nth_layer(path, kept, len(kept))
    assert one == 1 and np.array_equal(small, kept)


def _glb_lines(data: bytes, name: str) -> np.ndarray:
    """The segments (S,2,3) of the LINES primitive of node `name` in a binary glTF, read from its bytes."""
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20 : 20 + n])
    binary = 20 + n + 8
    mesh = next(node["mesh"] for node in doc["nodes"] if node.get("name") == name)
    (prim,) = doc["meshes"][mesh]["primitives"]
    assert prim.get("mode") == 1  # LINES: each pair of vertices one segment

    def read(k, dtype, width):
        acc = doc["accessors"][k]
        view = doc["bufferViews"][acc["bufferView"]]
        at = binary + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        return np.frombuffer(data, dtype=dtype, count=acc["count"] * width, offset=at).reshape(acc["count"], -1)

    xyz = read(prim["attributes"]["POSITION"], np.float32, 3)
    if "indices" in prim:
        kind = {5125: np.uint32, 5123: np.uint16}[doc["accessors"][prim["indices"]]["componentType"]]
        xyz = xyz[read(prim["indices"], kind, 1)[:, 0]]
    return xyz.reshape(-1, 2, 3)


def test_cell_glb_holds_every_drawn_move_as_a_segment(nachi, rng):
    """The path in cell.glb: each work move of the drawn points is one segment of the file's lines (read
    from the glTF's own bytes), and nothing else."""
    n = 400
    pts = np.column_stack([np.cumsum(rng.uniform(0.5, 2.0, n)), rng.uniform(-5, 5, n), np.full(n, 5.0)])
    pts += [0.0, -1600.0, 740.0]
    kind = np.where(rng.random(n) < 0.2, TRAVEL, DEPOSIT)
    path = Toolpath(pts, np.tile([0, 0, 1.0], (n, 1)), kind, np.zeros(n, int), np.full(n, 10.0), frame="base")
    scene = cell_scene("t", load_cell("paper_cell"), nachi, np.zeros((1, 6)), None, None, path)
    segs = _glb_lines(cell_glb(scene), "path deposit")
    line = path_polylines(path, scene.drawn, DEPOSIT)
    expected = np.stack([line[:-1], line[1:]], axis=1)
    expected = expected[np.isfinite(expected).all(axis=(1, 2))].astype(np.float32)

    assert len(segs) == len(expected) == int(((kind == DEPOSIT) & np.append(False, np.ones(n - 1, bool))).sum())
    assert sorted(map(tuple, segs.reshape(-1, 6).tolist())) == sorted(map(tuple, expected.reshape(-1, 6).tolist()))
