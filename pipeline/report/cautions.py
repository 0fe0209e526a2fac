"""The report's warnings, ranked: each says what it is, what it does to the part or the cell, and the
job key (or the command) that changes it. Rank 1 changes the part, 2 the motion, 3 the inputs; the
cell's provisional values come last, as one item listing them all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot.wording import counted

#: An uncompensated sag larger than this fraction of the layer height is a warning.
SAG_LAYER_FRACTION = 0.25


@dataclass(frozen=True)
class Caution:
    """A warning: rank (1 first), what, its consequence, the key or command that changes it."""

    rank: int
    what: str
    consequence: str
    change: str


def sag_caution(sag_mm, compensated: bool, layer_mm: float) -> Caution | None:
    """The tool's weight sagging the TCP by more than SAG_LAYER_FRACTION of a layer, uncompensated."""
    if sag_mm is None or compensated or not layer_mm or sag_mm[0] <= SAG_LAYER_FRACTION * layer_mm:
        return None
    return Caution(
        1,
        f"the tool's weight sags the TCP up to {sag_mm[0]:.2f} mm (RMS {sag_mm[1]:.2f} mm), "
        f"{100 * sag_mm[0] / layer_mm:.0f} % of the {layer_mm:g} mm layer",
        "the layers land low by a height that changes across the part: uneven beads, a part out of tolerance",
        "[placement] compensate_deflection = true (first measure the joint stiffnesses: robohm identify-stiffness)",
    )


#: A bead further than this from its section (beyond the starts and stops) is a warning.
BEAD_TOLERANCE = 0.05


def bead_caution(process: dict) -> Caution | None:
    """The bead further than BEAD_TOLERANCE from its section beyond the edge length of the starts and stops,
    with the screw's steps following the robot (postproc.bead)."""
    worst = process.get("bead_worst")
    if worst is None or worst <= BEAD_TOLERANCE:
        return None
    return Caution(
        1,
        f"the bead leaves its section by up to {100 * worst:.1f} % beyond {process['bead_edge_mm']:g} mm of each "
        f"start and stop (the screw's {process['screw_response_s']:g} s response cannot follow the robot's speed)",
        "beads that swell and thin where the arm speeds up or slows: a part out of tolerance there",
        "a shorter [extruder] step_s, a gentler path (a larger [post] work_zone_mm, a lower [process] speed_mm_s), "
        "or measure the screw's [extruder] response_s",
    )


def edge_caution(position, region, plate_xy, step_mm: float) -> Caution | None:
    """The placement found at the edge of its search region in x or y (the region cut to the plate)."""
    if position is None or region is None:
        return None
    x0, x1, y0, y1 = region[:4]
    if plate_xy is not None:
        x0, x1, y0, y1 = max(x0, plate_xy[0]), min(x1, plate_xy[1]), max(y0, plate_xy[2]), min(y1, plate_xy[3])
    tol = max(step_mm / 2.0, 1e-6)
    edges = []
    for name, v, lo, hi in (("x", position[0], x0, x1), ("y", position[1], y0, y1)):
        low = abs(v - lo) < tol
        if hi - lo > tol and (low or abs(v - hi) < tol):
            edges.append(f"{name} = {v:g} mm, the region's {'min' if low else 'max'}")
    if not edges:
        return None
    return Caution(
        2,
        f"the placement lies on the edge of its search region: {', '.join(edges)}",
        "a better place may lie beyond it: more accuracy or stiffness than this run found",
        "widen [placement] region (it is cut to the build plate)",
    )


def caution_of(text: str) -> Caution:
    """A warning the verifier, the placement or the model repair gave as text, with what it means."""
    if "singularity" in text or text.startswith("points near singularities"):
        return Caution(
            2,
            text,
            "near a singularity the joints turn fast for little TCP motion: the controller may slow or stop",
            "[placement] weight_singularity (or move the part: [placement] region)",
        )
    if text.startswith("repair:"):
        return Caution(3, text, "the part sliced is the repaired model, not the file as given", "fix the model file")
    if "not simulated" in text:
        return Caution(2, text, "those moves are not checked", "robohm's own programs need none: re-post the job")
    return Caution(2, text, "", "")


def ranked(cautions: list[Caution | None]) -> list[Caution]:
    """The cautions, rank first, in their given order within a rank."""
    kept = [c for c in cautions if c is not None]
    return [kept[i] for i in np.argsort([c.rank for c in kept], kind="stable")]


def provisional_item(names: list[str], cell_name: str) -> str:
    """The one line standing for every provisional value of the cell."""
    return f"{counted(len(names), 'value')} of {cell_name} provisional, not measured"


#: What changes a failure, by words of its message (the first match wins).
_FIXES = (
    (
        "would turn at",
        "lower [process] speed_mm_s (work) or travel_speed_mm_s, or place the part where the "
        "joints turn less ([placement] region, angles_deg)",
    ),
    ("TCP speed limit", "lower [process] speed_mm_s or travel_speed_mm_s"),
    ("of (or beyond) its limits", "[placement] region or angles_deg (a place farther from the joint's limit)"),
    ("singularity", "[placement] weight_singularity, or region (a place away from the singularity)"),
    (
        "collides",
        "[placement] region (move the part), [process] clearance_mm or travel_clearance_mm, or the cell's fixtures",
    ),
    ("runs into", "[placement] region, or the cell's fixtures"),
    ("clearance", "[placement] region (move the part away), or the cell's min_clearance_mm"),
    ("larger than the build plate", "a smaller part, or the cell's [table]"),
    ("reaches the whole path", "[placement] region and angles_deg (a place the arm reaches), or a smaller part"),
    ("out of reach", "[placement] region (nearer the robot)"),
)


def problem_fix(text: str) -> str:
    """The job key (or the cell's) that changes a failure, from its message; "" when robohm cannot tell."""
    return next((fix for words, fix in _FIXES if words in text), "")
