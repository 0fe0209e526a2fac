"""Build plans (Paper IV §5 (4)-(6)): precedence, machinability, and the plan with fewest switches.

Every subpart is deposited, then machined. An operation on subpart i is possible when its tool
can approach along i's build direction d_i: the corridor swept from i's far end along d_i by the
tool's cross-section (i's outline seen along d_i, grown by the tool radius) must not hit any
subpart already built (the nozzle for depositing, the cutter for machining). Subpart B built on
A (B rests on A along d_B) must wait for A. Among all operation orders that satisfy this, the
plan with the fewest deposition <-> machining switches is chosen, then the shortest estimated
time (deposit volume / rate + machined area / rate + switches * switch cost).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import manifold3d as m3
import networkx as nx
import numpy as np
import trimesh

from robot.exceptions import PlanningError
from slicing.crosssection import to_manifold
from slicing.decompose import (
    Subpart,
    adjacency,
    check_support_free,
    decompose,
    precedence,
    to_part_frame,
)
from slicing.layers import layer_frame


@dataclass(frozen=True)
class PlanSettings:
    """Tools (mm), overhang limit (deg), rates (mm^3/s, mm^2/s), switch cost (s), enumeration cap."""

    limit_deg: float = 45.0
    nozzle_radius: float = 10.0
    tool_radius: float = 5.0
    tool_length: float = 150.0
    deposit_rate: float = 2000.0
    machine_rate: float = 200.0
    switch_cost_s: float = 600.0
    max_plans: int = 200
    step: float | None = None


@dataclass
class BuildPlan:
    """Subparts (part frame), precedence DiGraph, chosen operation order, its switches, and the
    alternatives considered (feasible or not, with the reason). T_part_mesh maps the input mesh
    into the part frame."""

    subparts: list[Subpart]
    graph: nx.DiGraph
    order: list[tuple[str, int]]
    switches: int
    alternatives: list[dict] = field(default_factory=list)
    adjacency: nx.Graph = field(default_factory=nx.Graph)
    events: list = field(default_factory=list)
    T_part_mesh: np.ndarray = field(default_factory=lambda: np.eye(4))
    estimated_s: float = 0.0

    def to_dict(self) -> dict:
        return {
            "subparts": [
                {
                    "index": s.index,
                    "name": s.name,
                    "direction": np.round(s.direction, 9).tolist(),
                    "volume_mm3": round(s.volume, 6),
                    "bounds_mm": np.round(s.mesh.bounds, 6).tolist(),
                    "undercut_mm2": round(s.undercut_area, 3),
                }
                for s in self.subparts
            ],
            "precedence": sorted([list(e) for e in self.graph.edges]),
            "adjacency": sorted([sorted(e) for e in self.adjacency.edges]),
            "order": [list(o) for o in self.order],
            "switches": self.switches,
            "estimated_s": round(self.estimated_s, 3),
            "events": [[round(z, 6), k] for z, k in self.events],
            "alternatives": self.alternatives,
            "T_part_mesh": np.round(self.T_part_mesh, 9).tolist(),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, sort_keys=True)

    def to_dot(self) -> str:
        """The precedence graph in Graphviz DOT; nodes labelled with their operation steps."""
        step = {}
        for k, (op, i) in enumerate(self.order):
            step.setdefault(i, []).append(f"{op[0].upper()}{k + 1}")
        lines = ["digraph build_plan {", "  rankdir=BT;"]
        for s in self.subparts:
            d = ",".join(f"{v:g}" for v in np.round(s.direction, 3))
            lines.append(f'  n{s.index} [label="{s.index} {s.name}\\ndir ({d})\\n{" ".join(step.get(s.index, []))}"];')
        lines += [f"  n{a} -> n{b};" for a, b in sorted(self.graph.edges)]
        lines.append("}")
        return "\n".join(lines) + "\n"


def _corridor(sub: m3.Manifold, d: np.ndarray, radius: float, length: float) -> m3.Manifold:
    """The space a tool of `radius` sweeps approaching `sub` along d from its far end (length mm)."""
    F = layer_frame(d)
    to_local = np.hstack([F, np.zeros((3, 1))])
    local = sub.transform(to_local.tolist())
    top = float(np.asarray(local.bounding_box()).reshape(2, 3)[1, 2])
    shadow = local.project().offset(radius, m3.JoinType.Round)
    c = m3.Manifold.extrude(shadow, length).translate((0.0, 0.0, top + 1e-3))
    return c.transform(np.hstack([F.T, np.zeros((3, 1))]).tolist())


class _Checker:
    """Cached corridor collisions: blocked(op, i, j) = the op's tool on i hits built subpart j."""

    def __init__(self, subparts: list[Subpart], s: PlanSettings):
        self.mans = [to_manifold(p.mesh) for p in subparts]
        self.sub = subparts
        self.s = s
        self.cache: dict = {}

    def blocked_by(self, op: str, i: int, j: int) -> bool:
        key = (op, i, j)
        if key not in self.cache:
            r = self.s.nozzle_radius if op == "deposit" else self.s.tool_radius
            c = _corridor(self.mans[i], self.sub[i].direction, r, self.s.tool_length)
            self.cache[key] = (c ^ self.mans[j]).volume() > 1e-6
        return self.cache[key]

    def possible(self, op: str, i: int, built: frozenset) -> str | None:
        """None when possible, else the reason."""
        for j in sorted(built):
            if j != i and self.blocked_by(op, i, j):
                tool = "nozzle" if op == "deposit" else "cutter"
                towards = np.round(self.sub[i].direction, 3).tolist()
                return f"{op} {i}: the {tool} approaching along {towards} hits subpart {j}"
        return None


def switches(order) -> int:
    """Deposition <-> machining changes along an operation order."""
    return sum(1 for a, b in zip(order, order[1:]) if a[0] != b[0])


#: Most subparts a plan is searched for (the order search grows fast with their number).
MAX_SUBPARTS = 40
#: Most search states plan_orders expands before it gives up (bounded time on any part).
MAX_PLAN_STATES = 50_000


def plan_orders(subparts: list[Subpart], graph: nx.DiGraph, checker: _Checker, cap: int, max_states: int | None = None):
    """Depth-first over operation orders: (feasible orders, the first failure reasons), fewest switches first.

    More than max_states expansions is a PlanningError (bounded time on any part).
    """
    n = len(subparts)
    max_states = MAX_PLAN_STATES if max_states is None else max_states
    feasible, failures = [], []
    best = [np.inf]
    expanded = [0]

    def walk(order, deposited: frozenset, machined: frozenset, sw: int):
        if sw > best[0] or len(feasible) >= cap:
            return
        expanded[0] += 1
        if expanded[0] > max_states:
            raise PlanningError(
                f"the build-order search of {n} subparts passed {max_states:,} states without "
                "finishing: the part splits into too many subparts to plan (simplify the model)"
            )
        if len(order) == 2 * n:
            feasible.append(list(order))
            best[0] = min(best[0], sw)
            return
        moves = []
        for i in range(n):
            if i not in deposited and all(p in deposited for p in graph.predecessors(i)):
                moves.append(("deposit", i))
            if i in deposited and i not in machined:
                moves.append(("machine", i))
        # keep the current operation going first: it finds low-switch orders early
        last = order[-1][0] if order else "deposit"
        moves.sort(key=lambda m: (m[0] != last, m[1]))
        progressed = False
        for op, i in moves:
            why = checker.possible(op, i, deposited)
            if why is not None:
                if len(failures) < cap:
                    failures.append({"order": [list(o) for o in order + [(op, i)]], "reason": why})
                continue
            progressed = True
            nd = deposited | {i} if op == "deposit" else deposited
            nm = machined | {i} if op == "machine" else machined
            walk(order + [(op, i)], nd, nm, sw + (1 if order and order[-1][0] != op else 0))
        if not progressed and not moves:
            return

    walk([], frozenset(), frozenset(), 0)
    return feasible, failures


def build_plan(mesh: trimesh.Trimesh, settings: PlanSettings | None = None) -> BuildPlan:
    """Decompose a part (any frame: it is moved onto its base face), order and check its operations."""
    s = settings or PlanSettings()
    part, T = to_part_frame(mesh)
    subs, sk = decompose(part, s.limit_deg, s.step)
    if len(subs) > MAX_SUBPARTS:
        raise PlanningError(
            f"the part splits into {len(subs)} subparts (limit {MAX_SUBPARTS}): too many to order and "
            "check; is the model one solid? (touching bodies, a non-manifold edge or thin slivers "
            "split it apart)"
        )
    bad = check_support_free(subs, s.limit_deg)
    if bad:
        raise PlanningError("the part cannot be made support-free with the allowed directions: " + "; ".join(bad))
    g = precedence(subs)
    if not nx.is_directed_acyclic_graph(g):
        cycle = nx.find_cycle(g)
        raise PlanningError(f"the decomposition is infeasible: subparts rest on each other in a cycle {cycle}")
    checker = _Checker(subs, s)
    feasible, failures = plan_orders(subs, g, checker, s.max_plans)
    if not feasible:
        why = failures[0]["reason"] if failures else "no operation could start"
        raise PlanningError(f"no build plan passes the machinability check ({why})")
    area = {p.index: float(p.mesh.area) for p in subs}

    def estimate(order):
        t = sum(subs[i].volume / s.deposit_rate if op == "deposit" else area[i] / s.machine_rate for op, i in order)
        return t + switches(order) * s.switch_cost_s

    feasible.sort(key=lambda o: (switches(o), estimate(o), [(op, i) for op, i in o]))
    best = feasible[0]
    alts = [
        {
            "order": [list(x) for x in o],
            "switches": switches(o),
            "estimated_s": round(estimate(o), 3),
            "feasible": True,
            "kept": k == 0,
        }
        for k, o in enumerate(feasible[: s.max_plans])
    ]
    alts += [dict(f, feasible=False, kept=False) for f in failures[: s.max_plans]]
    return BuildPlan(
        subs, g, [tuple(o) for o in best], switches(best), alts, adjacency(subs), sk.events, T, estimate(best)
    )
