"""3D text: glyph outlines from TTF/OTF/TTC fonts (fontTools), flattened, kerned, extruded.

Sizes are in mm: ``height_mm`` is the cap height (the height of "H"; 0.73 em for fonts
without Latin capitals), ``spacing`` extra advance between letters, ``line_gap`` the
baseline-to-baseline distance as a multiple of the height. The outline is centred on the
origin (the part frame: origin at the centre of the base face), the solid spans z 0..depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import manifold3d as m3
import numpy as np
import trimesh
from fontTools.pens.basePen import BasePen
from fontTools.pens.boundsPen import BoundsPen
from fontTools.ttLib import TTFont, TTLibError
from shapely.geometry import MultiPolygon

from robot.exceptions import InputError, RobohmError
from slicing.crosssection import from_manifold, to_shapely
from slicing.fonts import DEFAULT_FONT, FONT_ALIASES, font_path


def _font_key(font: str | None) -> tuple[str, int]:
    path, index = font_path(font)
    return str(path), index


@lru_cache(maxsize=8)
def _open_font(path: str, index: int) -> TTFont:
    try:
        return TTFont(path, fontNumber=index, lazy=True)
    except (TTLibError, OSError, AssertionError, IndexError) as exc:
        raise InputError(f"{path}: cannot read the font (face {index}): {exc}") from None


class _FlattenPen(BasePen):
    """Collects closed contours, flattening Bezier curves to a chord tolerance (font units)."""

    def __init__(self, glyphset, tol: float, dx: float, dy: float):
        super().__init__(glyphset)
        self.tol, self.dx, self.dy = tol, dx, dy
        self.contours: list[np.ndarray] = []
        self._pts: list[np.ndarray] = []

    def _moveTo(self, pt):
        self._pts = [np.array([pt], dtype=float)]

    def _lineTo(self, pt):
        self._pts.append(np.array([pt], dtype=float))

    def _bezier(self, ctrl: np.ndarray, deviation: float) -> None:
        # a Bezier's chord error falls with the square of the piece count: n = sqrt(dev / tol)
        n = max(1, math.ceil(math.sqrt(deviation / self.tol)))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        if len(ctrl) == 3:
            p0, p1, p2 = ctrl
            pts = (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t**2 * p2
        else:
            p0, p1, p2, p3 = ctrl
            pts = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3
        self._pts.append(pts)

    def _qCurveToOne(self, pt1, pt2):
        ctrl = np.array([self._getCurrentPoint(), pt1, pt2], dtype=float)
        self._bezier(ctrl, np.linalg.norm(ctrl[0] - 2 * ctrl[1] + ctrl[2]) / 4.0)

    def _curveToOne(self, pt1, pt2, pt3):
        ctrl = np.array([self._getCurrentPoint(), pt1, pt2, pt3], dtype=float)
        dev = 0.75 * max(
            np.linalg.norm(ctrl[0] - 2 * ctrl[1] + ctrl[2]), np.linalg.norm(ctrl[1] - 2 * ctrl[2] + ctrl[3])
        )
        self._bezier(ctrl, dev)

    def _closePath(self):
        pts = np.concatenate(self._pts) if self._pts else np.empty((0, 2))
        if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]
        if len(pts) >= 3:
            self.contours.append(pts + [self.dx, self.dy])
        self._pts = []

    _endPath = _closePath


def _pair_kerning(font: TTFont):
    """A function (left glyph, right glyph) -> x advance adjustment in font units (GPOS, else 'kern')."""
    lookups = []
    if "GPOS" in font and font["GPOS"].table.FeatureList is not None:
        gpos = font["GPOS"].table
        indices = sorted(
            {i for fr in gpos.FeatureList.FeatureRecord if fr.FeatureTag == "kern" for i in fr.Feature.LookupListIndex}
        )
        for i in indices:
            lookup = gpos.LookupList.Lookup[i]
            subs = []
            for st in lookup.SubTable:
                if lookup.LookupType == 9:
                    if st.ExtensionLookupType != 2:
                        continue
                    st = st.ExtSubTable
                elif lookup.LookupType != 2:
                    continue
                subs.append(st)
            lookups.append(subs)
    flat = {}
    if not lookups and "kern" in font:
        for table in getattr(font["kern"], "kernTables", []):
            flat.update(getattr(table, "kernTable", {}))

    def kern(left: str, right: str) -> float:
        if flat:
            return float(flat.get((left, right), 0))
        total = 0.0
        for subs in lookups:
            for st in subs:
                cov = st.Coverage.glyphs
                if left not in cov:
                    continue
                if st.Format == 1:
                    pairs = st.PairSet[cov.index(left)].PairValueRecord
                    rec = next((r for r in pairs if r.SecondGlyph == right), None)
                    if rec is None:
                        continue
                    total += getattr(rec.Value1, "XAdvance", 0) or 0
                else:
                    c1 = st.ClassDef1.classDefs.get(left, 0)
                    c2 = st.ClassDef2.classDefs.get(right, 0)
                    total += getattr(st.Class1Record[c1].Class2Record[c2].Value1, "XAdvance", 0) or 0
                break  # the first subtable that covers the pair applies
        return total

    return kern


@dataclass(frozen=True)
class GlyphPlacement:
    """A glyph placed by the layout: its character, glyph name and origin in font units."""

    char: str
    glyph: str
    x: float
    y: float


@dataclass(frozen=True)
class _Font:
    tt: TTFont
    label: str
    cmap: dict
    glyphset: object
    cap: float


def _load(font: str | None) -> _Font:
    path, index = font_path(font)
    tt = _open_font(str(path), index)
    cmap = tt.getBestCmap() or {}
    glyphset = tt.getGlyphSet()
    return _Font(tt, f"{font or DEFAULT_FONT} ({path.name}#{index})", cmap, glyphset, _cap_height(tt, glyphset, cmap))


def font_cmap(font: str | None) -> dict:
    """The character map (code point -> glyph name) of a font alias or file."""
    path, index = font_path(font)
    return _open_font(str(path), index).getBestCmap() or {}


def fonts_with(text: str) -> list[str]:
    """The font aliases whose fonts have a glyph for every character of `text` (line breaks aside)."""
    need = {ord(ch) for ch in text if ch != "\n"}
    found = []
    for alias in FONT_ALIASES:
        try:
            cmap = font_cmap(alias)
        except InputError:  # an alias whose package is not installed
            continue
        if need <= cmap.keys():
            found.append(alias)
    return found


def _font_hint(text: str, font: str | None) -> str:
    """'; font "alias" has every character' for the first alias that covers the whole text, else ''."""
    others = [a for a in fonts_with(text) if a != (font or DEFAULT_FONT)]
    return f'; the font "{others[0]}" has every character of the text (font = "{others[0]}")' if others else ""


def glyph_positions(
    text: str, font: str | None = None, spacing_units: float = 0.0, line_gap: float = 1.5
) -> list[GlyphPlacement]:
    """Glyph origins (font units) of `text`: advances plus pair kerning, lines line_gap caps apart."""
    f = _load(font)
    kern = _pair_kerning(f.tt)
    placed = []
    for row, line in enumerate(text.split("\n")):
        x, prev = 0.0, None
        y = -row * line_gap * f.cap
        for ch in line:
            if ord(ch) not in f.cmap:
                raise InputError(
                    f"text: character '{ch}' (U+{ord(ch):04X}) is not in font {f.label}{_font_hint(text, font)}"
                )
            glyph = f.cmap[ord(ch)]
            if prev is not None:
                x += kern(prev, glyph)
            placed.append(GlyphPlacement(ch, glyph, x, y))
            x += f.glyphset[glyph].width + spacing_units
            prev = glyph
    return placed


def _layout(
    text: str, font: str | None, height_mm: float, spacing: float, line_gap: float, tolerance_mm: float
) -> list[np.ndarray]:
    """Flattened glyph contours of `text` in mm."""
    if not text or not text.strip():
        raise InputError("text: nothing to write (the text is empty)")
    for name, v in (("height_mm", height_mm), ("line_gap", line_gap), ("tolerance_mm", tolerance_mm)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"text: {name} must be a positive number, got {v!r}")
    f = _load(font)
    scale = height_mm / f.cap  # mm per font unit
    contours: list[np.ndarray] = []
    for g in glyph_positions(text, font, spacing / scale, line_gap):
        pen = _FlattenPen(f.glyphset, tolerance_mm / scale, g.x, g.y)
        f.glyphset[g.glyph].draw(pen)
        contours.extend(c * scale for c in pen.contours)
    if not contours:
        raise InputError(f"text: {text!r} has no visible glyphs in font {f.label}")
    return contours


def _cap_height(tt: TTFont, glyphset, cmap) -> float:
    os2 = tt["OS/2"] if "OS/2" in tt else None
    cap = getattr(os2, "sCapHeight", 0) if os2 is not None else 0
    if cap and cap > 0:
        return float(cap)
    if ord("H") in cmap:
        pen = BoundsPen(glyphset)
        glyphset[cmap[ord("H")]].draw(pen)
        if pen.bounds:
            return float(pen.bounds[3])
    return 0.73 * tt["head"].unitsPerEm


#: Text limits: cap height (mm) and characters; beyond them no cell can work the result.
MAX_TEXT_HEIGHT_MM = 10_000.0
MAX_TEXT_CHARS = 10_000


def _cross_section(text, font, height_mm, spacing, line_gap, tolerance_mm) -> m3.CrossSection:
    for name, v, lo, hi in (
        ("height_mm", height_mm, 0.0, MAX_TEXT_HEIGHT_MM),
        ("line_gap", line_gap, 0.0, 100.0),
        ("tolerance_mm", tolerance_mm, 1e-4, 10.0),
        ("spacing", spacing, -1000.0, 1000.0),
    ):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi and (v > 0 or name == "spacing")):
            raise InputError(f"text: {name} = {v!r}: expected a number in {lo:g}..{hi:g}")
    if len(text) > MAX_TEXT_CHARS:
        raise InputError(f"text: {len(text):,} characters (limit {MAX_TEXT_CHARS:,})")
    try:
        contours = _layout(text, font, height_mm, spacing, line_gap, tolerance_mm)
    except RobohmError:
        raise
    except Exception as exc:  # fontTools reads tables lazily: a damaged font fails here, in many ways
        _open_font(*_font_key(font)).close()  # do not keep the damaged file open or cached
        _open_font.cache_clear()
        raise InputError(f"font {font or DEFAULT_FONT}: cannot read the font ({type(exc).__name__}: {exc})") from None
    # TrueType and CFF outlines both fill by the nonzero winding rule
    cs = m3.CrossSection(contours, m3.FillRule.NonZero)
    lo, hi = np.asarray(cs.bounds()).reshape(2, 2)
    return cs.translate(tuple(-(lo + hi) / 2.0))


def text_outline(
    text: str,
    font: str | None = None,
    height_mm: float = 20.0,
    spacing: float = 0.0,
    line_gap: float = 1.5,
    tolerance_mm: float = 0.02,
) -> MultiPolygon:
    """The filled outline of `text` (mm, centred on the origin) as a shapely MultiPolygon."""
    return to_shapely(_cross_section(text, font, height_mm, spacing, line_gap, tolerance_mm))


def text_model(
    text: str,
    font: str | None = None,
    height_mm: float = 20.0,
    depth_mm: float = 2.0,
    spacing: float = 0.0,
    line_gap: float = 1.5,
    tolerance_mm: float = 0.02,
) -> trimesh.Trimesh:
    """`text` extruded depth_mm along +z into a watertight mesh (mm), outline centred on the origin."""
    if not (isinstance(depth_mm, (int, float)) and math.isfinite(depth_mm) and depth_mm > 0):
        raise InputError(f"text: depth_mm must be a positive number, got {depth_mm!r}")
    cs = _cross_section(text, font, height_mm, spacing, line_gap, tolerance_mm)
    mesh = from_manifold(m3.Manifold.extrude(cs, float(depth_mm)))
    mesh.metadata["robohm_source"] = f"text {text!r} in {font or DEFAULT_FONT}"
    return mesh
