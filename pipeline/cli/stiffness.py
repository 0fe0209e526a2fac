"""`robohm identify-stiffness`: the six joint stiffnesses fitted to measured TCP displacements."""

from __future__ import annotations

import argparse

import numpy as np
from rich.console import Console

from pipeline.cli.options import said, status
from pipeline.stiffnessjob import stiffness_outputs
from robot.model import load_robot


def identify_stiffness(args: argparse.Namespace, console: Console) -> int:
    """The joint stiffnesses (N m/rad, 95 % intervals), a robot TOML fragment and a measurement plan."""
    model = load_robot(args.robot)
    if args.target is not None:
        T = np.eye(4)
        T[:3, 3] = args.target
        model = model.with_tool(T)
    with status(args, console, "identifying the joint stiffnesses"):
        files, lines = stiffness_outputs(model, args.measurements, args.output)
    return said(console, lines, files)
