"""Measured surfaces: B-spline surfaces from probe grids and scans (Paper III §2.2).

GraphSurface is z(x, y): the exact bicubic interpolant of a probe grid (it passes through every
probe point) or a least-squares smoothing spline of scattered scan points. ParametricSurface
is p(u, v) = (x, y, z)(u, v) through a grid of 3D points (Paper III eqs 1-6); its height at
(x0, y0) is found by Newton-Raphson on (u, v) (eq 7). Both refuse to extrapolate: points
outside the measured domain (GraphSurface: plus an allowed margin; ParametricSurface: outside
[0, 1]^2) raise OutsideSurfaceError. Measured points are checked before use: a probe point far
from its neighbours' surface, or a scan with many points off its fit, is an error. mm throughout.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import LSQBivariateSpline, RectBivariateSpline
from scipy.spatial import cKDTree

from robot.exceptions import InputError
from vision.scan_checks import check_fit_spread, check_fit_within_points, check_height_field


class SurfaceWarning(UserWarning):
    """Something about a measured surface the user should know (irregular grid, outliers)."""


class OutsideSurfaceError(InputError):
    """Points lie outside the measured domain (extrapolation was not allowed)."""


@dataclass
class GraphSurface:
    """z(x, y) as a bivariate spline over the domain [xmin, xmax] x [ymin, ymax] (mm)."""

    spline: object
    domain: tuple[float, float, float, float]
    residuals: np.ndarray = field(default_factory=lambda: np.empty(0))
    outliers: int = 0
    kind: str = "probe"

    def _check(self, x, y, margin: float) -> None:
        x0, x1, y0, y1 = self.domain
        out = (x < x0 - margin) | (x > x1 + margin) | (y < y0 - margin) | (y > y1 + margin)
        if np.any(out):
            i = int(np.flatnonzero(out.ravel())[0])
            raise OutsideSurfaceError(
                f"{int(out.sum())} points lie outside the measured surface x {x0:g}..{x1:g}, y {y0:g}..{y1:g} mm "
                f"(margin {margin:g} mm); the first is point {i} at ({np.ravel(x)[i]:.2f}, {np.ravel(y)[i]:.2f}): "
                "measure a larger area or allow a margin"
            )

    def inside(self, x, y, margin: float = 0.0) -> np.ndarray:
        x0, x1, y0, y1 = self.domain
        x, y = np.asarray(x, float), np.asarray(y, float)
        return (x >= x0 - margin) & (x <= x1 + margin) & (y >= y0 - margin) & (y <= y1 + margin)

    def height(self, x, y, margin: float = 0.0) -> np.ndarray:
        """z (mm) at (x, y) (arrays of any shape); OutsideSurfaceError beyond domain + margin."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        self._check(x, y, margin)
        return self.spline.ev(x, y)

    def normal(self, x, y, margin: float = 0.0) -> np.ndarray:
        """Unit upward normals (..., 3) at (x, y)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        self._check(x, y, margin)
        zx, zy = self.spline.ev(x, y, dx=1), self.spline.ev(x, y, dy=1)
        n = np.stack([-zx, -zy, np.ones_like(zx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def read_points(path: str | Path) -> np.ndarray:
    """x, y, z rows (mm) from a CSV/whitespace text file (a header line is allowed); errors name the line."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    rows, header_seen = [], False
    for no, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        parts = text.replace(",", " ").replace(";", " ").split()
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            if not rows and not header_seen:  # the first non-empty line may name the columns
                header_seen = True
                continue
            raise InputError(f"{path}, line {no}: expected three numbers x, y, z, got {text!r}") from None
        if len(vals) != 3 or not np.all(np.isfinite(vals)):
            raise InputError(f"{path}, line {no}: expected three finite numbers x, y, z, got {text!r}")
        rows.append(vals)
    if len(rows) < 4:
        raise InputError(f"{path}: only {len(rows)} points; a surface needs at least a 4 x 4 grid")
    return np.asarray(rows)


class ProbeOutlierError(InputError):
    """A probe point lies far from the surface its neighbours describe (a mistyped or cut value)."""


def probe_deviations(points: np.ndarray, neighbours: int = 8) -> np.ndarray:
    """|z - z_fit| (N,) mm of each point against the quadratic z(x, y) that its `neighbours`
    nearest neighbours in (x, y) give, the point itself left out (a leave-one-out check)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    k = min(neighbours, len(p) - 1)
    _, idx = cKDTree(p[:, :2]).query(p[:, :2], k=k + 1)
    nb = idx[:, 1:]
    d = p[nb, :2] - p[:, None, :2]  # neighbours relative to the point, scaled for conditioning
    d = d / np.maximum(np.abs(d).max(axis=(1, 2), keepdims=True), 1e-12)
    x, y = d[..., 0], d[..., 1]
    A = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)
    coef = np.linalg.pinv(A) @ p[nb, 2][..., None]
    return np.abs(p[:, 2] - coef[:, 0, 0])


def check_probe_points(
    points: np.ndarray, max_deviation_mm: float, source: str = "probe grid", warn_only: bool = False
) -> np.ndarray:
    """Each probe point against its neighbours (probe_deviations): ProbeOutlierError (or a
    SurfaceWarning with warn_only) naming the worst point beyond max_deviation_mm; the deviations."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(p) < 9:
        return np.zeros(len(p))
    dev = probe_deviations(p)
    bad = np.flatnonzero(dev > max_deviation_mm)
    if bad.size:
        i = int(bad[np.argmax(dev[bad])])
        msg = (
            f"{source}: point {i + 1} at (x {p[i, 0]:g}, y {p[i, 1]:g}) has z = {p[i, 2]:g} mm, {dev[i]:.1f} mm from "
            f"the surface its neighbours give (limit {max_deviation_mm:g} mm; {bad.size} point"
            f"{'s' * (bad.size != 1)} beyond it): a mistyped or cut-off value?"
        )
        if not warn_only:
            raise ProbeOutlierError(msg + " Fix the value, or raise [measurement] max_probe_deviation_mm")
        warnings.warn(msg, SurfaceWarning, stacklevel=2)
    return dev


def fit_probe_surface(
    points: np.ndarray, max_deviation_mm: float | None = 5.0, source: str = "probe grid", warn_only: bool = False
) -> GraphSurface:
    """The exact bicubic interpolant z(x, y) of a complete probe grid (Paper III Table 3.1 style).

    Every (x, y) of the grid must be probed once; a missing or repeated point is an error
    naming it. Fewer than 4 distinct x or y values cannot carry a bicubic surface. Each point is
    first checked against its neighbours (check_probe_points; max_deviation_mm None skips it).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    xs, ys = np.unique(np.round(p[:, 0], 6)), np.unique(np.round(p[:, 1], 6))
    if len(xs) < 4 or len(ys) < 4:
        raise InputError(
            f"probe grid: {len(xs)} x {len(ys)} distinct positions; a bicubic surface needs at least 4 x 4"
        )
    if len(p) != len(xs) * len(ys):
        have = {(round(a, 6), round(b, 6)) for a, b in p[:, :2]}
        missing = [(a, b) for a in xs for b in ys if (a, b) not in have]
        if missing:
            a, b = missing[0]
            raise InputError(
                f"probe grid: {len(missing)} of {len(xs) * len(ys)} grid points missing, e.g. "
                f"(x={a:g}, y={b:g}); probe the full {len(xs)} x {len(ys)} grid (or use a scan fit)"
            )
        raise InputError(f"probe grid: {len(p) - len(xs) * len(ys)} points probed twice")
    if max_deviation_mm is not None:  # a complete grid: now each point against its neighbours
        check_probe_points(p, max_deviation_mm, source, warn_only)
    Z = np.full((len(xs), len(ys)), np.nan)
    ix = np.searchsorted(xs, np.round(p[:, 0], 6))
    iy = np.searchsorted(ys, np.round(p[:, 1], 6))
    Z[ix, iy] = p[:, 2]
    if np.isnan(Z).any():
        raise InputError("probe grid: points probed twice")
    spline = RectBivariateSpline(xs, ys, Z, kx=3, ky=3, s=0)
    res = spline.ev(p[:, 0], p[:, 1]) - p[:, 2]
    return GraphSurface(spline, (xs[0], xs[-1], ys[0], ys[-1]), res, 0, "probe")


def fit_scan_surface(
    points: np.ndarray,
    knot_spacing: float | None = None,
    reject_sigma: float = 4.0,
    iterations: int = 3,
    max_outlier_fraction: float = 0.05,
    min_reject_mm: float = 0.1,
) -> GraphSurface:
    """Least-squares smoothing bicubic spline z(x, y) of scattered scan points, with outlier rejection.

    The cloud must be one height field (vision.scan_checks). Interior knots are spaced
    `knot_spacing` mm (default: about 6 points per knot cell from the point density); points
    further than reject_sigma robust standard deviations from the fit, and further than
    min_reject_mm (a scanner's noise, or what the knots cannot follow of an exact smooth
    surface, is no outlier), are dropped and the fit repeated. The fit must stay within its
    points' heights (vision.scan_checks). Residual statistics stay on the surface.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 16:
        raise InputError(f"scan surface: {len(p)} points; need at least 16")
    x0, x1 = p[:, 0].min(), p[:, 0].max()
    y0, y1 = p[:, 1].min(), p[:, 1].max()
    if x1 - x0 <= 0 or y1 - y0 <= 0:
        raise InputError("scan surface: the points span no area in x and y")
    check_height_field(p, "scan surface")
    if knot_spacing is None:
        knot_spacing = float(np.sqrt((x1 - x0) * (y1 - y0) * 36.0 / len(p)))  # ~36 points per knot cell
    nx = int(np.clip((x1 - x0) / knot_spacing, 0, 40))
    ny = int(np.clip((y1 - y0) / knot_spacing, 0, 40))
    tx = np.linspace(x0, x1, nx + 2)[1:-1]
    ty = np.linspace(y0, y1, ny + 2)[1:-1]
    keep = np.ones(len(p), dtype=bool)
    spline = None
    for _ in range(iterations):
        if keep.sum() < 16:
            raise InputError(
                f"scan surface: {int(keep.sum())} of {len(p)} points lie on one smooth surface; a fit needs at least 16"
            )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                spline = LSQBivariateSpline(
                    p[keep, 0], p[keep, 1], p[keep, 2], tx, ty, kx=3, ky=3, bbox=[x0, x1, y0, y1]
                )
            except ValueError as exc:  # too few points for the knots, or all on a line
                raise InputError(f"scan surface: the points cannot carry a bicubic fit ({exc})") from None
        res = spline.ev(p[:, 0], p[:, 1]) - p[:, 2]
        mad = 1.4826 * np.median(np.abs(res[keep] - np.median(res[keep])))
        new = np.abs(res) <= max(reject_sigma * mad, min_reject_mm)
        if np.array_equal(new, keep):
            break
        keep = new
    check_fit_within_points(spline, p[keep])
    check_fit_spread(res[keep], p[keep, 2])
    outliers = int((~keep).sum())
    if outliers > max_outlier_fraction * len(p):
        raise InputError(
            f"scan surface: {outliers} of {len(p)} points ({100 * outliers / len(p):.1f} %) lie off the "
            f"fitted surface (limit {100 * max_outlier_fraction:g} %): the scan is not one smooth surface "
            "(crop it to the work area, or check the file)"
        )
    if outliers:
        warnings.warn(f"scan surface: {outliers} of {len(p)} points rejected as outliers", SurfaceWarning, stacklevel=2)
    return GraphSurface(spline, (x0, x1, y0, y1), res[keep], outliers, "scan")


@dataclass
class ParametricSurface:
    """p(u, v) = (x, y, z)(u, v) over [0, 1]^2 through a (r, s, 3) grid of points (Paper III eq 1-6)."""

    sx: object
    sy: object
    sz: object
    grid: np.ndarray

    @staticmethod
    def through(grid: np.ndarray) -> "ParametricSurface":
        g = np.asarray(grid, dtype=float)
        if g.ndim != 3 or g.shape[2] != 3 or min(g.shape[:2]) < 4:
            raise InputError("parametric surface: expected an (r, s, 3) grid of points with r, s >= 4")
        u = np.linspace(0.0, 1.0, g.shape[0])
        v = np.linspace(0.0, 1.0, g.shape[1])
        sx, sy, sz = (RectBivariateSpline(u, v, g[:, :, k], kx=3, ky=3, s=0) for k in range(3))
        return ParametricSurface(sx, sy, sz, g)

    def uv_of(self, x0, y0, tol: float = 1e-9, iterations: int = 30):
        """(u, v) with x(u, v) = x0 and y(u, v) = y0 by Newton-Raphson (eq 7), vectorised; and a
        converged mask. The first guess inverts the grid's bilinear corners."""
        x0, y0 = np.asarray(x0, dtype=float).ravel(), np.asarray(y0, dtype=float).ravel()
        c = self.grid
        # first guess: project onto the corner frame of the grid
        o, a, b = c[0, 0, :2], c[-1, 0, :2] - c[0, 0, :2], c[0, -1, :2] - c[0, 0, :2]
        M = np.linalg.inv(np.column_stack([a, b]))
        uv = (np.column_stack([x0, y0]) - o) @ M.T
        u, v = np.clip(uv[:, 0], 0, 1), np.clip(uv[:, 1], 0, 1)
        for _ in range(iterations):
            fx = self.sx.ev(u, v) - x0
            fy = self.sy.ev(u, v) - y0
            if np.all(fx * fx + fy * fy < tol * tol):
                break
            a11, a12 = self.sx.ev(u, v, dx=1), self.sx.ev(u, v, dy=1)
            a21, a22 = self.sy.ev(u, v, dx=1), self.sy.ev(u, v, dy=1)
            det = a11 * a22 - a12 * a21
            det = np.where(np.abs(det) < 1e-15, 1e-15, det)
            u = u - (a22 * fx - a12 * fy) / det
            v = v - (-a21 * fx + a11 * fy) / det
        fx = self.sx.ev(u, v) - x0
        fy = self.sy.ev(u, v) - y0
        ok = (fx * fx + fy * fy < (1e3 * tol) ** 2) & (u >= -1e-9) & (u <= 1 + 1e-9) & (v >= -1e-9) & (v <= 1 + 1e-9)
        return u, v, ok

    def _inside_uv(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) of points (x, y); OutsideSurfaceError where no such (u, v) in [0, 1]^2 exists."""
        u, v, ok = self.uv_of(x, y)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise OutsideSurfaceError(
                f"{int((~ok).sum())} points lie outside the measured surface; the first is "
                f"point {i} at ({np.ravel(x)[i]:.2f}, {np.ravel(y)[i]:.2f})"
            )
        return u, v

    def height(self, x, y, margin: float = 0.0) -> np.ndarray:
        """z(u, v) mm where (x(u, v), y(u, v)) = (x, y); OutsideSurfaceError where no such (u, v) in [0, 1]^2
        (margin is not used: the parametric domain is the grid's)."""
        u, v = self._inside_uv(x, y)
        return self.sz.ev(u, v).reshape(np.shape(x))

    def normal(self, x, y, margin: float = 0.0) -> np.ndarray:
        """Unit normals (..., 3), z up, of the surface at (x, y); OutsideSurfaceError as height."""
        shape = np.shape(x)
        u, v = self._inside_uv(x, y)
        pu = np.stack([self.sx.ev(u, v, dx=1), self.sy.ev(u, v, dx=1), self.sz.ev(u, v, dx=1)], axis=-1)
        pv = np.stack([self.sx.ev(u, v, dy=1), self.sy.ev(u, v, dy=1), self.sz.ev(u, v, dy=1)], axis=-1)
        n = np.cross(pu, pv)
        n *= np.sign(n[:, 2:3] + 1e-300)
        return (n / np.linalg.norm(n, axis=1, keepdims=True)).reshape(*shape, 3)
