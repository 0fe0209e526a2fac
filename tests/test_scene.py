"""The cell scene the viewer, the report's picture and cell.glb are drawn from: the robot's bodies
where FK puts them, the path's polylines move for move, a dense part simplified but the same shape."""

import numpy as np
import trimesh

from pipeline.report.scene import _SIDES, MAX_PART_FACES, THIN_LINK_MM, cell_scene, path_polylines, robot_bodies
from robot.cell import load_cell
from robot.kinematics import fk, joint_origins
from slicing.toolpath import DEPOSIT, TRAVEL, Toolpath


def test_robot_bodies_run_between_the_dh_origins_and_along_the_tool(nachi, rng):
    tool = load_cell("paper_cell").tool("extruder")
    q = rng.uniform(-60, 60, (3, 6))
    v, f, tool_from = robot_bodies(nachi, q, tool)
    per = 2 * _SIDES + 2  # each link: two rings and two cap centres (the last two vertices)
    links = v[:, : 6 * per].reshape(3, 6, per, 3)
    centres = links[:, :, 2 * _SIDES :]  # (K, 6 links, bottom/top, 3)
    o = joint_origins(nachi, q)
    assert np.allclose(centres[:, :, 0], o[:, :-1], atol=1e-6) and np.allclose(centres[:, :, 1], o[:, 1:], atol=1e-6)
    # the tool's body reaches from the flange to the TCP: its far end along the tool's z is the TCP
    flange = fk(nachi.with_tool(np.eye(4)), q)
    tcp = fk(nachi.with_tool(tool.tcp), q)[:, :3, 3]
    body = v[:, 6 * per :] - flange[:, None, :3, 3]
    along = np.einsum("kni,ki->kn", body, flange[:, :3, 2])
    assert np.allclose(along.min(axis=1), 0.0, atol=1e-6)
    assert np.allclose(along.max(axis=1), np.einsum("ki,ki->k", tcp - flange[:, :3, 3], flange[:, :3, 2]), atol=1e-6)
    assert tool_from == 6 * 4 * _SIDES and f[tool_from:].min() >= 6 * per  # the links' faces, then the tool's
    # each ring point is the body's radius from its axis (a link without a collision radius drawn thin)
    length = np.linalg.norm(o[:, 1:] - o[:, :-1], axis=2)
    real = length[0] > 1e-6  # the spherical wrist's zero-length link has no axis
    ring = links[:, :, :_SIDES][:, real]
    axis = (o[:, 1:] - o[:, :-1])[:, real] / length[:, real, None]
    rel = ring - o[:, :-1][:, real, None]
    radial = rel - np.einsum("kbsi,kbi->kbs", rel, axis)[..., None] * axis[:, :, None]
    drawn = np.where(np.asarray(nachi.link_radius) > 0, nachi.link_radius, THIN_LINK_MM)[real]
    assert np.allclose(np.linalg.norm(radial, axis=3), drawn[None, :, None], atol=1e-6)
    assert f.max() < v.shape[1]


def test_path_polylines_hold_each_move_of_the_kind_once():
    pts = np.column_stack([np.arange(9.0), np.zeros(9), np.zeros(9)])
    kind = np.array([TRAVEL, DEPOSIT, DEPOSIT, TRAVEL, TRAVEL, DEPOSIT, DEPOSIT, DEPOSIT, TRAVEL])
    path = Toolpath(pts, np.tile([0, 0, 1.0], (9, 1)), kind, np.zeros(9, int), np.full(9, 10.0), frame="base")
    line = path_polylines(path, np.arange(9), DEPOSIT)
    segs = {(a[0], b[0]) for a, b in zip(line[:-1], line[1:]) if np.isfinite(a).all() and np.isfinite(b).all()}
    expected = {(i - 1.0, float(i)) for i in range(1, 9) if kind[i] == DEPOSIT}  # move i-1 -> i has point i's kind
    assert segs == expected


def test_a_dense_part_is_simplified_for_the_view(nachi):
    part = trimesh.creation.icosphere(subdivisions=6, radius=100.0)  # 81,920 triangles
    part.apply_translation([0, -1600, 900])
    scene = cell_scene("t", load_cell("paper_cell"), nachi, np.zeros((1, 6)), None, part, None)
    (shown,) = [m for m in scene.meshes if m.name == "part"]
    assert len(shown.faces) <= MAX_PART_FACES and any("simplified" in n for n in scene.notes)
    simple = trimesh.Trimesh(shown.vertices, shown.faces)
    assert abs(simple.area - part.area) < 0.01 * part.area
    assert np.allclose(simple.bounds, part.bounds, atol=1.0)
