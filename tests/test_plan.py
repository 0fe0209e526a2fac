"""Multi-axis decomposition and build plans (Paper IV §5) on parts built in code."""

import itertools

import manifold3d as m3
import networkx as nx
import numpy as np
import pytest

from robot.exceptions import PlanningError
from slicing.crosssection import from_manifold, to_manifold
from slicing.decompose import base_face, overhang_area
from slicing.sequence import PlanSettings, _Checker, build_plan, switches


def box(x, y, z, at=(0, 0, 0)):
    return m3.Manifold.cube([x, y, z]).translate(at)


def cyl_y(r, y0, y1, z):
    return m3.Manifold.cylinder(y1 - y0, r, circular_segments=64).rotate((-90, 0, 0)).translate((0, y0, z))


PARTS = {
    # a foot plate, a stem and a crossbar overhanging 40 mm on both sides (90 deg overhang)
    "T": box(70, 70, 10, (-35, -35, 0)) + box(20, 20, 60, (-10, -10, 10)) + box(100, 20, 15, (-50, -10, 70)),
    # an L bracket whose arm overhangs on one side
    "L": box(70, 70, 10, (-35, -35, 0)) + box(20, 20, 60, (-10, -10, 10)) + box(60, 20, 15, (-10, -10, 70)),
    # a base with two branches
    "branches": box(80, 30, 10, (-40, -15, 0)) + box(15, 15, 40, (-40, -7.5, 10)) + box(15, 15, 40, (25, -7.5, 10)),
    # a bearing seat (Paper IV Fig 6.3 kind): plate, wall and a horizontal boss (its bore is machined)
    "bearing_seat": box(160, 100, 15, (-80, -50, 0)) + box(160, 20, 80, (-80, 30, 15)) + cyl_y(30, -10, 30.5, 60),
}


@pytest.fixture(scope="module", params=list(PARTS))
def planned(request):
    mesh = from_manifold(PARTS[request.param])
    return request.param, mesh, build_plan(mesh)


def test_subparts_are_support_free_measured_on_their_meshes(planned):
    name, _, plan = planned
    for s in plan.subparts:
        assert overhang_area(s.mesh, s.direction) < 1e-3, (name, s.name)
        assert s.mesh.is_watertight
    if name != "branches":
        assert any(abs(s.direction[2]) < 0.99 for s in plan.subparts)  # some subpart grows sideways


def test_subparts_partition_the_part(planned):
    name, mesh, plan = planned
    whole = to_manifold(mesh)
    total = sum(s.volume for s in plan.subparts)
    assert abs(total - whole.volume()) / whole.volume() < 1e-3
    mans = [to_manifold(s.mesh) for s in plan.subparts]
    for a, b in itertools.combinations(mans, 2):
        assert (a ^ b).volume() < 1e-6 * whole.volume()  # no overlap
    union = mans[0]
    for m in mans[1:]:
        union = union + m
    assert abs(union.volume() - whole.volume()) / whole.volume() < 1e-3


def test_graph_acyclic_and_plans_respect_it(planned):
    _, _, plan = planned
    assert nx.is_directed_acyclic_graph(plan.graph)
    for alt in [a for a in plan.alternatives if a["feasible"]] + [{"order": plan.order}]:
        order = [tuple(o) for o in alt["order"]]
        pos = {(op, i): k for k, (op, i) in enumerate(order)}
        for a, b in plan.graph.edges:
            assert pos[("deposit", a)] < pos[("deposit", b)]
        for i in range(len(plan.subparts)):
            assert pos[("deposit", i)] < pos[("machine", i)]


def test_chosen_plan_has_fewest_switches_by_brute_force(planned):
    name, mesh, plan = planned
    n = len(plan.subparts)
    if n > 4:
        pytest.fail(f"{name}: {n} subparts, too many for the brute force")
    checker = _Checker(plan.subparts, PlanSettings())
    best = None
    ops = [("deposit", i) for i in range(n)] + [("machine", i) for i in range(n)]
    for perm in itertools.permutations(ops):
        built, ok = set(), True
        for op, i in perm:
            if op == "deposit":
                if any(p not in built for p in plan.graph.predecessors(i)):
                    ok = False
            elif i not in built:
                ok = False
            if not ok or checker.possible(op, i, frozenset(built)) is not None:
                ok = False
                break
            if op == "deposit":
                built.add(i)
        if ok:
            best = switches(perm) if best is None else min(best, switches(perm))
    assert best is not None and plan.switches == best


def test_plain_block_is_one_subpart_one_operation_pair():
    plan = build_plan(from_manifold(box(40, 30, 20)))
    assert len(plan.subparts) == 1 and plan.order == [("deposit", 0), ("machine", 0)] and plan.switches == 1


def test_base_face_is_the_largest_face_the_part_stands_on():
    n, c, area = base_face(from_manifold(PARTS["T"]))
    assert np.allclose(n, [0, 0, -1]) and abs(area - 70 * 70) < 1e-6 and abs(c[2]) < 1e-9


def test_unbuildable_part_names_the_region():
    # a bore through a horizontal boss: its ceiling needs a bridge a 10 mm nozzle cannot reach sideways
    part = PARTS["bearing_seat"] - cyl_y(15, -15, 55, 60)
    with pytest.raises(PlanningError, match=r"(hits subpart|needs support)"):
        build_plan(from_manifold(part))


def test_plan_files(planned):
    name, _, plan = planned
    d = plan.to_dict()
    assert d["switches"] == plan.switches and len(d["subparts"]) == len(plan.subparts)
    dot = plan.to_dot()
    assert dot.startswith("digraph") and dot.count("->") == plan.graph.number_of_edges()
