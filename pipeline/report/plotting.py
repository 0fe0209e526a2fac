"""matplotlib as robohm's pictures use it: the Agg backend, CJK-capable titles, and PNG/SVG files
without version or date stamps (the same job gives byte-identical pictures)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
from matplotlib import font_manager  # noqa: E402

from slicing.fonts import font_path  # noqa: E402

__all__ = ["plt", "save_figure"]


def _register_cjk_fallback() -> None:
    """Let titles show CJK text: add Noto Sans CJK (when installed) as a fallback font."""
    try:
        path, _ = font_path("noto-sans-cjk-sc")
        font_manager.fontManager.addfont(str(path))
        names = {f.name for f in font_manager.fontManager.ttflist if f.fname == str(path)}
        plt.rcParams["font.family"] = ["DejaVu Sans", *sorted(names)]
    except Exception:  # no CJK font: titles fall back to DejaVu Sans alone
        pass


_register_cjk_fallback()


def save_figure(fig, out: Path) -> None:
    """Write the figure to `out` (PNG or SVG by its suffix) without stamps, and close it."""
    out = Path(out)
    # no version or date stamps: the same job gives byte-identical pictures
    meta = {"Software": None} if out.suffix.lower() == ".png" else {"Date": None, "Creator": None}
    fig.savefig(out, metadata=meta)
    plt.close(fig)
