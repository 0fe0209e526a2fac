"""`robohm map`'s output folder: a map of the papers computed and written whole (atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.outputs import atomic_dir
from pipeline.report.maps import MAPS
from robot.model import RobotModel


def write_map(
    kind: str, model: RobotModel, out_dir: str | Path, executor=None, load=None, metric: str = "physical"
) -> tuple[list[Path], str]:
    """Compute map `kind` and write its CSV and PNG files into out_dir (atomically).

    executor and metric: the accuracy study's (chunks run on the executor); load: the stiffness
    map's TCP wrench (N, N*m)."""
    out_dir = Path(out_dir)
    kwargs = (
        {"executor": executor, "metric": metric}
        if kind == "accuracy"
        else ({"load": np.asarray(load, float)} if kind == "stiffness" and load is not None else {})
    )
    with atomic_dir(out_dir) as tmp:
        names, summary = MAPS[kind](model, tmp, **kwargs)
    return [out_dir / n for n in names], summary
