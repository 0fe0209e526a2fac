"""Text models: watertight solids, exact volume, kerning against HarfBuzz, CJK, chord tolerance."""

import numpy as np
import pytest
import shapely
import uharfbuzz as hb  # the test extra installs it: an independent shaper

from robot.exceptions import InputError
from slicing.fonts import font_path
from slicing.text import _load, glyph_positions, text_model, text_outline


def test_text_solid_is_watertight_with_volume_area_times_depth():
    outline = text_outline("BOEING", height_mm=40)
    mesh = text_model("BOEING", height_mm=40, depth_mm=2.5)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert abs(mesh.volume - outline.area * 2.5) < 1e-6 * mesh.volume
    assert np.allclose(mesh.bounds[:, 2], [0, 2.5])
    lo, hi = mesh.bounds[:, :2]
    assert np.allclose((lo + hi) / 2, 0, atol=1e-9)  # centred on the part frame's origin


def test_cap_height_is_the_height_of_H():
    outline = text_outline("H", height_mm=40)
    assert abs((outline.bounds[3] - outline.bounds[1]) - 40.0) < 1e-6


@pytest.mark.parametrize("text", ["AVATAR", "To Wa", "BOEING"])
def test_kerning_matches_harfbuzz(text):
    path, _ = font_path(None)
    font = hb.Font(hb.Face(hb.Blob.from_file_path(str(path))))
    buf = hb.Buffer()
    buf.add_str(text)
    buf.guess_segment_properties()
    hb.shape(font, buf, {"kern": True, "liga": False})
    x_hb = np.concatenate([[0], np.cumsum([p.x_advance for p in buf.glyph_positions])[:-1]])
    x_ours = [g.x for g in glyph_positions(text)]
    assert np.allclose(x_ours, x_hb)


def test_kerning_changes_advances():
    """A-V and T-o are kerned in DejaVu Sans: the kerned origins differ from plain advances."""
    f = _load(None)
    for text in ("AV", "To"):
        g = glyph_positions(text)
        plain = f.glyphset[g[0].glyph].width
        assert g[1].x < plain - 50


def test_chinese_text_with_cjk_font():
    outline = text_outline("激光", font="noto-sans-cjk-sc", height_mm=40)
    assert outline.is_valid and outline.area > 0
    mesh = text_model("激光", font="noto-sans-cjk-sc", height_mm=40, depth_mm=1)
    assert mesh.is_watertight and abs(mesh.volume - outline.area) < 1e-6 * mesh.volume


def test_missing_glyph_names_character_and_font():
    with pytest.raises(InputError, match=r"character '激' \(U\+6FC0\) is not in font dejavu-sans"):
        text_outline("激光")


def test_chord_tolerance_bounds_the_outline_error():
    fine = text_outline("OS", height_mm=50, tolerance_mm=0.001)
    coarse = text_outline("OS", height_mm=50, tolerance_mm=0.2)
    assert shapely.hausdorff_distance(fine.boundary, coarse.boundary) <= 0.2 + 0.002
    assert len(shapely.get_coordinates(coarse)) < len(shapely.get_coordinates(fine))


def test_two_lines_stack_downwards():
    one = text_outline("AB", height_mm=10)
    two = text_outline("AB\nAB", height_mm=10, line_gap=1.5)
    assert abs(two.area - 2 * one.area) < 1e-6 * two.area
    assert abs((two.bounds[3] - two.bounds[1]) - (10 * 1.5 + (one.bounds[3] - one.bounds[1]))) < 1e-6


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"text": ""}, "nothing to write"),
        ({"text": "A", "height_mm": -1}, "height_mm"),
        ({"text": "A", "font": "/no/such.ttf"}, "no such file"),
    ],
)
def test_bad_text_arguments(kw, message):
    with pytest.raises(InputError, match=message):
        text_outline(**kw)
