"""Run records in Jupyter: the HTML of :meth:`RunRecord._repr_html_` and :meth:`RunRecord.show`.

``record_html`` is the summary table (:func:`robots_nash.sim.record.summary_html`) beside the error
plot as an inline PNG; ``show`` displays the table, every figure ``run`` writes (PNG outputs) and,
if there is one, the video as an HTML5 ``<video>`` element (embedded, so the notebook file carries
it). IPython is needed only by ``show`` (``pip install "robots_nash[notebook]"``).
"""
from __future__ import annotations

import base64
import io
from pathlib import Path

from ..sim.record import RunRecord, summary_html
from . import plots

__all__ = ["VIDEO_EMBED_MAX_BYTES", "figure_png", "record_html", "show"]

#: Larger videos are linked rather than embedded (a notebook carries embedded videos as base64).
VIDEO_EMBED_MAX_BYTES = 50 * 2**20


def figure_png(fig, dpi: int = 90) -> bytes:
    """A matplotlib figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def record_html(record: RunRecord) -> str:
    """The summary table and, when the record has errors, the error plot (inline PNG), side by side."""
    table = summary_html(record)
    if record.nash_equilibrium is None:
        return table
    png = base64.b64encode(figure_png(plots.error(record), dpi=70)).decode("ascii")
    return (f"<div style='display:flex;gap:1.5em;align-items:flex-start'><div>{table}</div>"
            f"<img alt='error max_i |x_i - x_i*| against time' src='data:image/png;base64,{png}' "
            f"style='max-width:480px'/></div>")


def show(record: RunRecord, video=None) -> None:
    """Display ``record``: the summary table, the figures of ``run`` and the video (if any)."""
    try:
        from IPython.display import HTML, Image, Video, display
    except ImportError as exc:
        raise ImportError(f"RunRecord.show() needs IPython ({exc}); pip install \"robots_nash[notebook]\"") from exc
    display(HTML(summary_html(record)))
    for make in plots.RUN_FIGURES.values():
        display(Image(data=figure_png(make(record)), format="png"))
    path = video if video is not None else record.meta.get("video_path")
    if path is not None and Path(path).is_file():
        embed = Path(path).stat().st_size <= VIDEO_EMBED_MAX_BYTES
        display(Video(str(path), embed=embed, mimetype="video/mp4", html_attributes="controls loop muted",
                      width=960))
