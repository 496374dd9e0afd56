"""Files a run writes: summary.json, trajectory.npz, events.csv, table.md and the figures;
then the video and its stills (final.png, poster.png; :func:`write_run_video`). What the summary
says is built in :mod:`robots_nash.app.summary` (its names are importable from here too).

Crash and interrupt safety
--------------------------
The files of one command go through one :func:`output_batch`: each is written completely into
a staging directory inside the output directory, then all of them are moved into place in one
step, or none (:mod:`robots_nash.app.rundir`: the manifest of what the program wrote, the
commit with its rollback, the leftovers of dead runs). A file the program did not write is
never replaced or removed. An :class:`OSError` while writing (a full disk, ENOSPC) becomes one
:class:`OutputWriteError`, the directory as it was. :func:`probe_directory` checks before a
run that files can be created in its output directory at all.

Determinism
-----------
The same scenario and seed give byte-identical files except the ``wall_time_s`` line of
``summary.json``: ``trajectory.npz`` is written with fixed zip timestamps (1980-01-01),
unlike :func:`numpy.savez_compressed`, which stamps the current time; a PDF figure carries no
creation date and an SVG one no date, and its element ids come from a fixed salt
(:func:`figure_bytes`).

Figures
-------
Every figure is written once per format of ``output.figure_formats`` (``png``, ``pdf``, ``svg``),
at ``output.dpi``: ``strategies.png`` becomes ``strategies.pdf`` too with ``["png", "pdf"]``
(:func:`figure_names`). The names a command may write are claimed up front with those formats
(:func:`run_file_names`), so a user's own ``broadcasts.pdf`` is refused like a user's
``broadcasts.png``; a rerun that drops a format removes the program's earlier files of it
(and only those).
"""
from __future__ import annotations

import contextlib
import gc
import io
import json
import os
import zipfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from ..physics.wheels import wheel_arrays
from ..sim.record import RunRecord
from . import plots, tables
from .config.schema import DEFAULT_DPI, FIGURE_FORMATS
from .rundir import MANIFEST, PROBE_BYTES, ForeignFileError, OutputWriteError, Staging, commit_staging, probe_directory
from .summary import (
    SAFETY_TOLERANCE,
    graph_warnings,
    json_safe,
    run_summary,
    safety_summary,
    versions,
    video_caption,
)

__all__ = ["DATA_FILES", "DEFAULT_DPI", "FIGURE_FORMATS", "ForeignFileError", "NPY_BLOCK_BYTES",
           "NPZ_COMPRESS_LEVEL", "OPTIONAL_FILES", "OutputBatch", "OutputWriteError", "PROBE_BYTES", "RUN_FILES",
           "SAFETY_TOLERANCE", "STILL_FILES", "SVG_HASH_SALT", "VIDEO_FILES", "ZIP_EPOCH", "events_csv",
           "GC_BYTES", "figure_bytes", "figure_names", "graph_warnings", "json_safe", "output_batch", "png_bytes",
           "probe_directory", "run_file_names", "run_summary", "safety_summary", "table_md", "topology_arrays",
           "versions", "video_caption", "write_npz", "write_run_files", "write_run_outputs", "write_run_video"]

#: The data files ``run`` writes (its figures are :data:`~robots_nash.app.plots.RUN_FIGURES`).
DATA_FILES = ("summary.json", "trajectory.npz", "events.csv", "table.md")
#: The file names ``run`` writes with the default ``output.figure_formats`` (besides the optional video).
RUN_FILES = (*DATA_FILES, *(f"{stem}.png" for stem in plots.RUN_FIGURES))
#: The stills ``run`` writes next to the video: the last frame, and the whole run's trajectories over it.
STILL_FILES = ("final.png", "poster.png")
#: Files ``run`` writes only for some scenarios (``graph.png``: a graph that changes; ``graph.pdf`` / ``.svg``
#: too with those ``output.figure_formats``); a run that does not write them removes an earlier run's.
OPTIONAL_FILES = ("graph.png",)
#: The video files ``run`` may write; a run that writes neither removes an earlier run's.
VIDEO_FILES = ("video.mp4", "video.gif")
#: Timestamp of every member of a written ``.npz`` (the zip format's epoch).
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
#: ``svg.hashsalt`` of every SVG figure: its clip-path and glyph ids are then the same run to run.
SVG_HASH_SALT = "robots_nash"


#: Records (positions, velocities, estimate snapshots) above this many bytes have each run figure
#: collected as soon as it is saved, so that at most one figure's arrays are alive at a time.
GC_BYTES = 16 * 2**20


def figure_names(stems: Iterable[str], formats: Iterable[str] = ("png",)) -> list[str]:
    """The file names of the figures ``stems`` in ``formats``, stem by stem in :data:`FIGURE_FORMATS`
    order: ``figure_names(["error"], ["svg", "png"]) == ["error.png", "error.svg"]``."""
    wanted = set(formats)
    return [f"{stem}.{fmt}" for stem in stems for fmt in FIGURE_FORMATS if fmt in wanted]


def run_file_names(output=None, changing_graph: bool = False) -> list[str]:
    """Every data file and figure ``run`` writes (no video) with the ``[output]`` table ``output``
    (its ``figure_formats``; None: PNG only); ``graph.*`` too for a graph that changes."""
    formats = ("png",) if output is None else output.figure_formats
    stems = [*plots.RUN_FIGURES, *(["graph"] if changing_graph else [])]
    return [*DATA_FILES, *figure_names(stems, formats)]


def figure_bytes(fig, fmt: str = "png", dpi: int = DEFAULT_DPI) -> bytes:
    """``fig`` as ``fmt`` (``"png"``, ``"pdf"`` or ``"svg"``) bytes, the same for the same figure.

    A PNG is what :meth:`~matplotlib.figure.Figure.savefig` writes (no timestamp); a PDF is
    written without ``CreationDate`` and an SVG without ``Date`` and with the element-id salt
    :data:`SVG_HASH_SALT` (matplotlib otherwise stamps the time and draws random ids).
    ``dpi`` sets the pixel size of a PNG and the resolution of the raster parts (images) of a
    PDF / SVG; their lines and text stay vectors.
    """
    if fmt not in FIGURE_FORMATS:
        raise ValueError(f"figure format: expected one of {', '.join(FIGURE_FORMATS)}, got {fmt!r}")
    from matplotlib import rc_context

    buf = io.BytesIO()
    if fmt == "png":
        fig.savefig(buf, format="png", dpi=dpi)
    elif fmt == "pdf":
        fig.savefig(buf, format="pdf", dpi=dpi, metadata={"CreationDate": None})
    else:
        with rc_context({"svg.hashsalt": SVG_HASH_SALT}):
            fig.savefig(buf, format="svg", dpi=dpi, metadata={"Date": None})
    return buf.getvalue()


class OutputBatch:
    """Files of one command, staged under their final names and committed together.

    Use through :func:`output_batch`. Each ``write_*`` method writes one file completely into
    the staging directory (:class:`~robots_nash.app.rundir.Staging`); :meth:`reserve` gives
    such a path for writers that may or may not write it; :meth:`commit` moves them all into
    place in one step (``summary.json`` last; :func:`~robots_nash.app.rundir.commit_staging`)
    and removes the earlier files of the same ``command`` that it did not write, when they
    are still as the program wrote them.
    """

    def __init__(self, directory: Path, command: str = "api", overwrite: bool = False, extend: bool = False):
        self.directory, self.command, self.overwrite, self.extend = Path(directory), command, overwrite, extend
        self.removed: list[str] = []
        self.committed = False
        self._names: list[str] = []
        self._reserved: set[str] = set()
        self._staging: Staging | None = None

    def _path(self, name: str) -> Path:
        if not name or name != Path(name).name or name in (".", "..") or name == MANIFEST:
            raise ValueError(f"an output name must be a plain file name, got {name!r}")
        if self._staging is None:
            self._staging = Staging(self.directory)
        if name not in self._names:
            self._names.append(name)
        return self._staging.file(name)

    def temp(self, name: str) -> Path:
        """An empty file (the usual permissions) that :meth:`commit` will move to ``directory / name``."""
        path = self._path(name)
        self._reserved.discard(name)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        os.close(fd)
        return path

    def write_bytes(self, name: str, data: bytes) -> Path:
        tmp = self.temp(name)
        tmp.write_bytes(data)
        return self.directory / name

    def write_text(self, name: str, text: str) -> Path:
        return self.write_bytes(name, text.encode("utf-8"))

    def write_summary(self, name: str, summary: dict) -> Path:
        return self.write_text(name, _summary_text(summary))

    def save_figure(self, name: str, fig, dpi: int = DEFAULT_DPI) -> Path:
        """``fig`` as ``name``, in the format its suffix names (``.pdf``, ``.svg``; PNG otherwise)."""
        fmt = Path(name).suffix[1:].lower()
        return self.write_bytes(name, figure_bytes(fig, fmt if fmt in FIGURE_FORMATS else "png", dpi))

    def save_figures(self, stem: str, fig, formats: Iterable[str] = ("png",),
                     dpi: int = DEFAULT_DPI) -> dict[str, Path]:
        """``fig`` as ``stem.<format>`` for each of ``formats`` (PNG first: its bytes do not depend on
        the other formats asked for); returns name -> final path."""
        return {name: self.save_figure(name, fig, dpi) for name in figure_names([stem], formats)}

    def write_trajectory(self, name: str, record: RunRecord) -> Path:
        _write_trajectory_to(self.temp(name), record)
        return self.directory / name

    def write_events_csv(self, name: str, record: RunRecord) -> Path:
        _write_chunks(self.temp(name), _events_chunks(record))
        return self.directory / name

    def reserve(self, name: str) -> Path:
        """A staging path with the final file name (and suffix): :meth:`commit` moves it to
        ``directory / name`` if a file was written there, and drops the name otherwise."""
        path = self._path(name)
        self._reserved.add(name)
        return path

    def drop(self, name: str) -> None:
        """Forget ``name`` (its staged file is deleted): :meth:`commit` will not write it."""
        if name in self._names:
            self._names.remove(name)
            self._reserved.discard(name)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._staging.file(name))

    @property
    def names(self) -> list[str]:
        """The file names the batch will write."""
        return [n for n in self._names if n not in self._reserved or self._staging.file(n).exists()]

    def commit(self) -> None:
        if self._staging is None:
            self._staging = Staging(self.directory)
        order = sorted(self.names, key=lambda n: n == "summary.json")  # stable: summary.json last
        self.removed = commit_staging(self._staging, self.command, order, overwrite=self.overwrite,
                                      extend=self.extend)
        self.committed = True
        self._staging = None

    def discard(self) -> None:
        if self._staging is not None:
            self._staging.remove()
            self._staging = None


@contextlib.contextmanager
def output_batch(directory: str | Path, *, command: str = "api", overwrite: bool = False,
                 extend: bool | None = None) -> Iterator[OutputBatch]:
    """Write a set of files into ``directory`` all at once (see :mod:`robots_nash.app.rundir`).

    ``directory`` (and missing parents) are created; if the block fails or is interrupted,
    the staged files are removed, the final names are untouched, and directories this call
    created are removed again when empty. The earlier files of ``command`` there that this
    batch does not write are removed when it commits (when they are still the program's),
    unless ``extend`` (default: only for ``command = "api"``): then the batch adds its files to
    the command's.

    Raises
    ------
    ForeignFileError
        A name to write holds a file the program did not write (unless ``overwrite``).
    OutputWriteError
        An :class:`OSError` while writing or committing (the directory is left as it was).
        An interrupt that arrives during the final moves is re-raised after them with
        ``committed_to = directory`` set on it.
    """
    d = Path(directory)
    created = [q for q in (d, *d.parents) if not q.exists()]
    batch = None
    try:
        d.mkdir(parents=True, exist_ok=True)
        batch = OutputBatch(d, command, overwrite, command == "api" if extend is None else extend)
        yield batch
        try:
            batch.commit()
        except BaseException as exc:
            if batch._staging is not None and batch._staging.done:  # the interrupt came after the last move
                batch.committed, batch._staging = True, None
                exc.committed_to = d
            raise
    except BaseException as exc:
        if getattr(exc, "committed_to", None) is None:
            if batch is not None:
                batch.discard()
            for q in created:  # deepest first
                with contextlib.suppress(OSError):
                    q.rmdir()
        if isinstance(exc, OSError) and not isinstance(exc, (OutputWriteError, ForeignFileError)):
            raise OutputWriteError(d, exc) from exc
        raise


def _write_chunks(path: Path, chunks: Iterable[str]) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        for chunk in chunks:
            fh.write(chunk)


def topology_arrays(record: RunRecord) -> dict[str, np.ndarray]:
    """The ``trajectory.npz`` members of a changing graph ({} for a fixed one): the link log
    (``topology_steps``, ``topology_i``, ``topology_j``, ``topology_weights``: at step s pair (i, j), i < j,
    got that weight, 0 = the link went down), the pairs at t = 0 (``topology_pairs0_i`` / ``_j`` /
    ``_weights``) and, at every recorded time ``times``, ``n_edges``, ``components`` and ``lambda2``
    (nan where not evaluated)."""
    log = record.topology
    if log is None:
        return {}
    i0, j0, w0 = log.pairs0
    series = log.series(record.times_s)
    return {"topology_steps": np.asarray(log.steps, dtype=np.int64), "topology_i": np.asarray(log.i, dtype=np.int64),
            "topology_j": np.asarray(log.j, dtype=np.int64), "topology_weights": np.asarray(log.weights, dtype=float),
            "topology_pairs0_i": np.asarray(i0, dtype=np.int64), "topology_pairs0_j": np.asarray(j0, dtype=np.int64),
            "topology_pairs0_weights": np.asarray(w0, dtype=float),
            "n_edges": np.asarray(series["n_edges"], dtype=np.int64),
            "components": np.asarray(series["components"], dtype=np.int64),
            "lambda2": np.asarray(series["lambda2"], dtype=float)}


def _summary_text(summary: dict) -> str:
    return json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n"


#: zlib level of ``trajectory.npz``: 1 is 4x faster than the default 6 on trajectories, 2 % larger.
NPZ_COMPRESS_LEVEL = 1


def write_npz(fh, arrays: dict[str, np.ndarray]) -> None:
    """:func:`numpy.savez_compressed` with fixed member timestamps (byte-reproducible) and zlib
    level :data:`NPZ_COMPRESS_LEVEL`; arrays are streamed in 16 MiB pieces (no copy of them)."""
    with zipfile.ZipFile(fh, mode="w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            for attr in ("compress_level", "_compresslevel"):  # public name from Python 3.13 on
                with contextlib.suppress(AttributeError):  # ZipInfo has __slots__
                    setattr(info, attr, NPZ_COMPRESS_LEVEL)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as member:
                _write_npy(member, np.asanyarray(value))


#: Piece size in which large arrays are handed to the compressor.
NPY_BLOCK_BYTES = 2**20


def _write_npy(fh, a: np.ndarray) -> None:
    """``np.lib.format.write_array`` (the same bytes) that hands a large C-contiguous array to ``fh``
    in :data:`NPY_BLOCK_BYTES` views of its memory, instead of numpy's 16 MiB buffered copies."""
    if a.nbytes <= NPY_BLOCK_BYTES or not a.flags.c_contiguous or a.dtype.hasobject:
        np.lib.format.write_array(fh, a, allow_pickle=False)
        return
    np.lib.format.write_array_header_1_0(fh, np.lib.format.header_data_from_array_1_0(a))
    raw = a.reshape(-1).view(np.uint8)
    for i in range(0, raw.size, NPY_BLOCK_BYTES):
        fh.write(raw[i:i + NPY_BLOCK_BYTES].data)


def _trajectory_arrays(record: RunRecord) -> dict[str, np.ndarray]:
    ne = record.nash_equilibrium
    return {"times": record.times_s, "positions": record.positions, "velocities": record.velocities,
            "errors": record.errors, "estimates": record.estimates,
            "estimate_times": record.estimate_times_s, "event_agents": record.events.agents,
            "event_times": record.events.times_s,
            "nash_equilibrium": np.full(record.positions.shape[1:], np.nan) if ne is None else ne,
            "dt_s": np.float64(record.dt_s),
            **({} if record.safety is None else {"safety_corrections": record.safety.corrections}),
            **topology_arrays(record), **wheel_arrays(record)}


def _write_trajectory_to(path: Path, record: RunRecord) -> None:
    with open(path, "wb") as fh:
        write_npz(fh, _trajectory_arrays(record))


def _events_chunks(record: RunRecord, rows: int = 65536) -> Iterator[str]:
    """The lines of ``events.csv`` in chunks of about ``rows`` rows (bounded memory)."""
    yield "agent,time_s\n"
    ev = record.events
    if ev.every_step:
        per = max(1, rows // max(1, ev.n_agents))
        for s0 in range(1, ev.n_steps + 1, per):
            t = ev.dt_s * np.arange(s0, min(s0 + per, ev.n_steps + 1))
            agents, times = np.tile(np.arange(ev.n_agents), t.size), np.repeat(t, ev.n_agents)
            yield "".join(f"{int(a)},{x:.10g}\n" for a, x in zip(agents, times))
    else:
        for i in range(0, len(ev.agents), rows):
            yield "".join(f"{int(a)},{x:.10g}\n" for a, x in
                          zip(ev.agents[i:i + rows], ev.times_s[i:i + rows]))


def events_csv(record: RunRecord) -> str:
    """``agent,time_s`` rows (0-based agent index), time order, t = 0 not included.

    For the continuous scheme every agent broadcasts at every step; the rows are expanded.
    """
    return "".join(_events_chunks(record))


def table_md(setup, record: RunRecord) -> str:
    """``table.md``: the Table 2 analogue with a short header."""
    s = setup.scenario
    head = (f"# {s.name or Path(setup.source).stem}: broadcasts per agent (Table 2 analogue)\n\n"
            f"Scheme `{s.communication.scheme}`, graph {getattr(setup, 'graph_label', setup.graph.name)}, step dt = "
            f"{s.simulation.dt_s:g} s, horizon {float(record.times_s[-1]) if record.times_s.size else 0.0:g} s. "
            f"Events are "
            f"broadcasts after t = 0 (the initial broadcast at t = 0 is not counted); intervals "
            f"in seconds, measured from t = 0. Agents numbered 1..N as in the paper.\n\n")
    note = f"\n**Diverged:** {record.message}\n" if record.diverged else ""
    return head + tables.table2(record) + note


def _nothing_recorded():
    """A figure saying that the record has no rows yet (a record taken before the first step)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 2.0))
    FigureCanvasAgg(fig)
    fig.text(0.5, 0.5, "nothing recorded yet (the record has no rows)", ha="center", va="center")
    return fig


def write_run_files(batch: OutputBatch, setup, record: RunRecord, summary: dict) -> dict[str, Path]:
    """Write every data file and figure of a run (:func:`run_file_names`: the figures in each of
    ``output.figure_formats``, at ``output.dpi``) into ``batch``; return name -> final path."""
    title = setup.scenario.name or Path(setup.source).stem
    o = setup.scenario.output
    written = {"trajectory.npz": batch.write_trajectory("trajectory.npz", record),
               "events.csv": batch.write_events_csv("events.csv", record),
               "table.md": batch.write_text("table.md", table_md(setup, record))}
    large = sum(a.nbytes for a in (record.positions, record.velocities, record.estimates)) > GC_BYTES
    makers = dict(plots.RUN_FIGURES, **({"graph": plots.graph} if record.topology is not None else {}))
    for stem, make in makers.items():
        fig = make(record) if record.times_s.size else _nothing_recorded()
        fig.suptitle(title, fontsize="small")
        written.update(batch.save_figures(stem, fig, o.figure_formats, o.dpi))
        fig.clear()  # a figure is a web of reference cycles: free it now, not at some later gc
        del fig
        if large:  # a full collection costs ~0.1 s: worth it only where the figures' data is big
            gc.collect()
    written["summary.json"] = batch.write_summary("summary.json", summary)
    return written


def write_run_outputs(out_dir: str | Path, setup, record: RunRecord, summary: dict, *,
                      overwrite: bool = False) -> dict[str, Path]:
    """Write every data file of a run into ``out_dir`` (created if needed); return name -> path.

    All files go through one :func:`output_batch` (``summary.json`` moved into place last):
    if this is interrupted, ``out_dir`` keeps exactly what it held before. An earlier run's
    files there that this one does not write (``video.mp4``, ``graph.png``...) are removed
    when they are still as the program wrote them; files the program did not write are never
    touched, and one in the way of a name this writes is an error unless ``overwrite``.
    """
    with output_batch(out_dir, command="run", overwrite=overwrite) as batch:
        return write_run_files(batch, setup, record, summary)


# ---- video and stills ---------------------------------------------------------------------------
def png_bytes(image: np.ndarray) -> bytes:
    """A (H, W, 3) uint8 image (rows from the top) as PNG bytes (Pillow; no timestamp, reproducible)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def write_run_video(out_dir: str | Path, setup, record: RunRecord, *, progress=None,
                    write_video=None, overwrite: bool = False) -> dict[str, Path]:
    """Render ``video.mp4`` (and ``video.gif`` when ``output.gif``), then ``final.png`` and ``poster.png``.

    The run is rendered once (:func:`robots_nash.render.video.write_video`, with the scenario's
    ``[output]`` and ``[plant]`` settings) into the staging directory of one :func:`output_batch`
    (command ``run``, adding to the run's files), so an interrupt or a failure leaves the
    directory as it was.

    Parameters
    ----------
    out_dir : str or Path
        The directory (created if missing; ``run`` writes the other outputs there first).
    setup : robots_nash.app.config.Setup
        The scenario and its core objects.
    record : RunRecord
        The run to draw.
    progress : callable(frame, n_frames), optional
        Called about 100 times during the export.
    write_video : callable, optional
        The renderer (default :func:`robots_nash.render.video.write_video`); the stills are
        written when its result holds ``final_frame`` / ``poster_frame``.
    overwrite : bool
        Replace files of these names that the program did not write.

    Returns
    -------
    dict
        File name -> path of everything written.

    Raises
    ------
    robots_nash.render.video.VideoUnavailable
        No GL context (nothing of the video is written then).
    OutputWriteError
        The encoder failed, or the disk filled up (the directory as it was).
    ForeignFileError
        ``video.mp4`` (or a still) there is not the program's, and not ``overwrite``.
    """
    if write_video is None:
        from ..render.video import write_video
    out, o = Path(out_dir), setup.scenario.output
    written: dict[str, Path] = {}
    with output_batch(out, command="run", overwrite=overwrite, extend=True) as batch:
        mp4 = batch.reserve("video.mp4")
        gif = batch.reserve("video.gif") if o.gif else None
        result = write_video(record, mp4, graph=setup.graph, plant_options=setup.scenario.plant,
                             fps=o.fps, speed=o.speed, width=o.width, height=o.height, camera=o.camera,
                             layout=o.layout, flash_s=o.flash_s, caption=video_caption(setup), stills=True,
                             gif_path=gif,
                             progress=progress, **setup.scene_extras())
        for name, key in zip(STILL_FILES, ("final_frame", "poster_frame")):
            image = result.get(key)
            if image is not None:
                batch.write_bytes(name, png_bytes(image))
        written = {name: out / name for name in batch.names}
    if "video.mp4" in written:  # the renderer named the staged file; the video now lives here
        record.meta["video_path"] = str(written["video.mp4"])
    return written
