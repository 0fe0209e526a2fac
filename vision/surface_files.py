"""A measured surface from its file, in one place: probe grids and scans alike (robot frame;
the file's lengths in mm, m or inch, vision.units)."""

from __future__ import annotations

import warnings
from pathlib import Path

from robot.choices import UNITS
from robot.exceptions import InputError
from vision.clouds import read_cloud
from vision.surface import (
    GraphSurface,
    ProbeOutlierError,
    SurfaceWarning,
    fit_probe_surface,
    fit_scan_surface,
    read_points,
)
from vision.units import in_mm

#: How a file is taken: a probe grid, a scan, or by its content ("auto").
ROLES = ("auto", "probe", "scan")
CLOUD_SUFFIXES = (".ply", ".pcd")


def load_surface(
    path: str | Path,
    role: str = "auto",
    max_probe_deviation_mm: float | None = 5.0,
    warn_probe_outliers: bool = False,
    max_scan_outlier_fraction: float = 0.05,
    units: str = "mm",
) -> GraphSurface:
    """The surface of a probe-grid or scan file whose lengths are in `units` (UNITS), in mm.

    role "probe": the exact bicubic interpolant of a complete grid (each point first checked
    against its neighbours, max_probe_deviation_mm); "scan": a smoothing fit of the cloud
    (refused when more than max_scan_outlier_fraction of it lies off the fit); "auto": .ply/.pcd
    files are scans, other files probe grids when they hold a complete grid, else scans (with a
    SurfaceWarning saying so).
    """
    if role not in ROLES:
        raise InputError(f"surface role: expected one of {', '.join(ROLES)}, got {role!r}")
    if units not in UNITS:
        raise InputError(f"measurement units: expected one of {', '.join(UNITS)}, got {units!r}")
    p = Path(path)
    if role == "scan" or (role == "auto" and p.suffix.lower() in CLOUD_SUFFIXES):
        cloud = in_mm(read_cloud(p), units, p)
        return fit_scan_surface(cloud, max_outlier_fraction=max_scan_outlier_fraction)
    pts = in_mm(read_points(p), units, p)
    try:
        return fit_probe_surface(pts, max_probe_deviation_mm, str(p), warn_probe_outliers)
    except ProbeOutlierError:
        raise
    except InputError as exc:
        if role == "probe" or "grid" not in str(exc):
            raise
        warnings.warn(
            f"{p}: not a complete probe grid ({exc}); fitting a smoothing surface instead", SurfaceWarning, stacklevel=2
        )
        return fit_scan_surface(pts, max_outlier_fraction=max_scan_outlier_fraction)
