"""`robohm plan MODEL -o OUT`: the build plan's JSON, DOT, picture, subpart meshes and toolpaths."""

from __future__ import annotations

from pathlib import Path

import networkx as nx

from pipeline.outputs import atomic_dir
from pipeline.report.plotting import plt, save_figure
from slicing.multiaxis import plan_toolpath
from slicing.parts import check_part_size, load_model
from slicing.sequence import BuildPlan, build_plan
from slicing.toolpath import write_toolpath


def plan_figure(plan: BuildPlan, out: Path, title: str = "") -> Path:
    """The precedence graph, nodes coloured by build direction, labelled with their operation steps."""
    g = plan.graph
    step = {}  # the CLI's notation: step number, then D (deposit) or M (machine) and the subpart
    for k, (op, i) in enumerate(plan.order):
        step.setdefault(i, []).append(f"{k + 1}:{op[0].upper()}{i}")
    pos = {}
    for level, nodes in enumerate(nx.topological_generations(g)):
        for k, n in enumerate(sorted(nodes)):
            pos[n] = (k - (len(nodes) - 1) / 2.0, level)
    fig, ax = plt.subplots(figsize=(7, 5), dpi=100)
    colors = ["tab:blue" if abs(plan.subparts[n].direction[2]) > 0.99 else "tab:orange" for n in g.nodes]
    nx.draw_networkx(
        g,
        pos,
        ax=ax,
        node_color=colors,
        node_size=3400,
        font_size=8,
        arrows=True,
        labels={n: f"subpart {n}\n{' '.join(step.get(n, []))}" for n in g.nodes},
    )
    order = " ".join(f"{op[0].upper()}{i}" for op, i in plan.order)
    ax.set_title(
        f"{title} build plan: {plan.switches} deposit/machine switches, order {order}\n"
        "(blue: built along z, orange: sideways; k:D1 = step k deposits subpart 1, M machines it)",
        fontsize=9,
    )
    ax.axis("off")
    fig.tight_layout()
    save_figure(fig, out)
    return out


def write_plan_graph(plan: BuildPlan, tmp: Path, figure: str = "plan.png", title: str = "") -> list[str]:
    """plan.json, plan.dot and the picture (`figure`, relative to tmp) of a plan; their names."""
    (tmp / "plan.json").write_text(plan.to_json(), encoding="utf-8")
    (tmp / "plan.dot").write_text(plan.to_dot(), encoding="ascii")
    plan_figure(plan, tmp / figure, title=title)
    return ["plan.json", "plan.dot", figure]


def plan_files(plan: BuildPlan, tmp: Path, layer: float, track: float, overlap: float, formats=("npz",)) -> list[str]:
    """Write a plan's files into tmp: the graph, the subpart meshes and their toolpath (.npz, and
    CSV / JSON in `formats`); their names."""
    names = write_plan_graph(plan, tmp)
    for s in plan.subparts:
        s.mesh.export(tmp / f"subpart_{s.index}.stl")
        names.append(f"subpart_{s.index}.stl")
    path = plan_toolpath(plan, layer, track, overlap)
    names += write_toolpath(path, tmp, "toolpath_plan", formats)
    return names


def plan_outputs(
    model_path: str, out_dir: str, layer: float, track: float, overlap: float, units=None, formats=("npz",)
):
    """`robohm plan`: build the plan of a model file and write its files into out_dir; (plan, paths)."""
    mesh = load_model(model_path, units=units)
    check_part_size(mesh, layer, track)
    plan = build_plan(mesh)
    out = Path(out_dir)
    with atomic_dir(out) as tmp:
        names = plan_files(plan, tmp, layer, track, overlap, formats)
    return plan, [out / n for n in names]
