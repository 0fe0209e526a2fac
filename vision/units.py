"""Length units of measurement files: mm, m or inch in, mm out, with a plausibility check.

A cloud whose bounding-box diagonal is under MIN_EXTENT_MM or over MAX_EXTENT_MM once in mm is
refused with the unit that would make sense of it (a scan in metres read as mm spans a fraction
of a millimetre)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robot.choices import UNITS
from robot.exceptions import InputError

#: The plausible size (bounding-box diagonal, mm) of a measured surface in a robot cell.
MIN_EXTENT_MM, MAX_EXTENT_MM = 1.0, 20000.0


def in_mm(points: np.ndarray, units: str, path: Path) -> np.ndarray:
    """points (N,3) in `units` as mm; InputError, naming a unit that fits, when their extent is implausible."""
    mm = np.asarray(points, dtype=float) * UNITS[units]
    extent = float(np.linalg.norm(np.ptp(mm, axis=0))) if len(mm) else 0.0
    if MIN_EXTENT_MM <= extent <= MAX_EXTENT_MM:
        return mm
    raw = extent / UNITS[units]
    fits = [
        f'"{u}" (it would span {_length(raw * f)})'
        for u, f in UNITS.items()
        if u != units and MIN_EXTENT_MM <= raw * f <= MAX_EXTENT_MM
    ]
    hint = (
        ("; if the file is in another unit, say so ([measurement] units, or --units): " + " or ".join(fits))
        if fits
        else ""
    )
    raise InputError(
        f"{path}: the points span {_length(extent)} read as {units} (a measured surface spans "
        f"{MIN_EXTENT_MM:g} mm .. {MAX_EXTENT_MM / 1000:g} m){hint}"
    )


def _length(mm: float) -> str:
    return f"{mm / 1000:.3g} m" if mm >= 1000 else f"{mm:.3g} mm"
