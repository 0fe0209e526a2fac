"""Fonts embedded in a page: the subset of the glyphs it uses (fontTools' subsetter), so that its
text (CJK included) renders in any browser without the fonts installed."""

from __future__ import annotations

import base64
import io
import logging
from functools import lru_cache

from fontTools import subset
from fontTools.ttLib import TTFont

from slicing.fonts import DEFAULT_FONT, FONT_ALIASES, font_path
from slicing.text import font_cmap

logging.getLogger("fontTools.subset").setLevel(logging.ERROR)  # "FFTM NOT subset" and the like

#: The page's fonts in the order the browser tries them: Latin, Greek, Cyrillic first, then CJK.
PAGE_FONTS = (DEFAULT_FONT, "noto-sans-cjk-sc")


@lru_cache(maxsize=32)
def subset_font(alias: str, text: str) -> bytes:
    """The glyphs of `text` from the font `alias` as an OpenType file (bytes), without hinting (kept for
    the process: pages of one run, or of a batch of jobs, mostly use the same glyphs)."""
    path, index = font_path(alias)
    options = subset.Options()
    options.hinting = False
    options.desubroutinize = True
    options.name_IDs = ["*"]
    options.notdef_outline = True
    font = TTFont(str(path), fontNumber=index, lazy=True, recalcTimestamp=False)  # tables read as the subsetter asks
    sub = subset.Subsetter(options)
    sub.populate(text=text)
    sub.subset(font)
    buf = io.BytesIO()
    subset.save_font(font, buf, options)
    return buf.getvalue()


def font_face_css(text: str, family: str = "robohm", subset=subset_font) -> str:
    """@font-face rules embedding, of each page font, the glyphs of `text` it has and no earlier
    font had; the families are named family-0, family-1, ... (see font_stack). subset(alias, chars):
    the font file of those glyphs (bytes; default subset_font)."""
    rules, left = [], set(text) - {"\n", "\r", "\t"}
    for k, alias in enumerate(PAGE_FONTS):
        if not left or alias not in FONT_ALIASES:
            break
        cmap = font_cmap(alias)
        chars = "".join(sorted(c for c in left if ord(c) in cmap))
        if not chars:
            continue
        data = base64.b64encode(subset(alias, chars)).decode("ascii")
        rules.append(
            f"@font-face{{font-family:'{family}-{k}';src:url(data:font/otf;base64,{data}) format('opentype')}}"
        )
        left -= set(chars)
    return "\n".join(rules)


def font_stack(family: str = "robohm") -> str:
    """The CSS font-family list of the embedded fonts, then the system's sans-serif."""
    return ",".join(f"'{family}-{k}'" for k in range(len(PAGE_FONTS))) + ",sans-serif"
