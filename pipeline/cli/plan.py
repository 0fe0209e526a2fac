"""`robohm plan`: a multi-axis build plan (Paper IV) of a model."""

from __future__ import annotations

import argparse

import numpy as np
from rich.console import Console

from pipeline.cli.options import default, status, toolpath_formats, wrote
from pipeline.job import SCHEMA, check_number
from pipeline.planjob import plan_outputs


def plan(args: argparse.Namespace, console: Console) -> int:
    """Support-free subparts, the precedence graph and the order with the fewest deposit/machine switches."""
    p = SCHEMA["process"]
    values = {}
    for flag, key in (("--layer", "layer_height_mm"), ("--track", "track_width_mm"), ("--overlap", "overlap")):
        values[key] = default(args, flag[2:], "process", key)
        check_number(flag, p[key], values[key])
    with status(args, console, "planning the build"):
        plan, files = plan_outputs(
            args.model,
            args.output,
            values["layer_height_mm"],
            values["track_width_mm"],
            values["overlap"],
            args.units,
            toolpath_formats(args),
        )
    console.print(
        f"{len(plan.subparts)} subparts, {plan.switches} deposit/machine switches, order: "
        + " ".join(f"{op[0].upper()}{i}" for op, i in plan.order)
    )
    for s in plan.subparts:
        console.print(
            f"  subpart {s.index} ({s.name}): direction {np.round(s.direction, 3).tolist()}, {s.volume:.0f} mm3"
        )
    wrote(console, files)
    return 0
