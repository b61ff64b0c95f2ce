"""A Unicode font for reports (μ, σ, →, accented names): DejaVu Sans from matplotlib's data, else reportlab's Vera."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def report_fonts() -> tuple[str, str, str]:
    """(regular, bold, monospace) font names registered with reportlab."""
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.ttfonts import TTFont

    candidates = []
    try:
        import matplotlib

        ttf = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
        candidates.append((ttf / "DejaVuSans.ttf", ttf / "DejaVuSans-Bold.ttf", ttf / "DejaVuSansMono.ttf"))
    except ImportError:
        pass
    import reportlab

    rl = Path(reportlab.__file__).parent / "fonts"
    candidates.append((rl / "Vera.ttf", rl / "VeraBd.ttf", rl / "Vera.ttf"))
    for regular, bold, mono in candidates:
        if regular.is_file() and bold.is_file() and mono.is_file():
            pdfmetrics.registerFont(TTFont("HS-Regular", str(regular)))
            pdfmetrics.registerFont(TTFont("HS-Bold", str(bold)))
            pdfmetrics.registerFont(TTFont("HS-Mono", str(mono)))
            return "HS-Regular", "HS-Bold", "HS-Mono"
    return "Helvetica", "Helvetica-Bold", "Courier"
