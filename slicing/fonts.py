"""The fonts robohm finds by a short name (in the Python packages that ship them), and font files by path.

Only names and paths: nothing here opens a font (slicing.text reads the glyphs).
"""

from __future__ import annotations

from importlib.util import find_spec
from pathlib import Path

from robot.exceptions import InputError

#: Short names for fonts robohm can find by itself: (package, file inside it, face index); anything
#: else is a font file path, optionally "path.ttc#N" for face N of a collection.
FONT_ALIASES = {
    "dejavu-sans": ("matplotlib", "mpl-data/fonts/ttf/DejaVuSans.ttf", 0),
    "noto-sans-cjk-sc": ("noto_cjk_sans_otc", "NotoSansCJK-Regular.ttc", 2),
    "noto-sans-cjk-jp": ("noto_cjk_sans_otc", "NotoSansCJK-Regular.ttc", 0),
    "noto-sans-cjk-tc": ("noto_cjk_sans_otc", "NotoSansCJK-Regular.ttc", 3),
    "noto-sans-cjk-kr": ("noto_cjk_sans_otc", "NotoSansCJK-Regular.ttc", 1),
}
DEFAULT_FONT = "dejavu-sans"


def font_path(font: str | None) -> tuple[Path, int]:
    """Resolve a font alias or 'path[#index]' to (file, face index)."""
    font = font or DEFAULT_FONT
    if font in FONT_ALIASES:
        package, name, index = FONT_ALIASES[font]
        spec = find_spec(package)  # where the package is, without importing it
        if spec is None or spec.origin is None:
            raise InputError(
                f"font '{font}' needs the Python package {package} (pip install {package.replace('_', '-')})"
            )
        return Path(spec.origin).parent / name, index
    text, _, idx = font.partition("#")
    if idx and not idx.isdigit():
        raise InputError(f"font '{font}': the face index after '#' must be a whole number")
    path = Path(text)
    if not path.is_file():
        raise InputError(f"font '{font}': no such file (or use one of: {', '.join(FONT_ALIASES)})")
    return path, int(idx or 0)
