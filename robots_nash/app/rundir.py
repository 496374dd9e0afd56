"""An output directory the program shares with its user: what it wrote, how it commits, what it leaves.

Ownership
---------
Every commit writes a manifest, :data:`MANIFEST` (``.robots_nash-manifest.json``), listing per
command (``run``, ``compare``, ``sweep``, ``bench``, or ``api`` for :func:`output_batch` called from
Python) each file it wrote with its size and SHA-256. A file is *the program's* only when the
manifest lists it and its bytes still match; everything else in the directory is the user's.
A later commit replaces or removes only the program's files: an earlier ``run``'s ``video.mp4``
that a ``--no-video`` rerun does not write is removed (a directory never mixes two runs), a
``video.mp4`` the user put there is never touched. A name this commit must write that holds a
user's file is refused up front (:func:`check_targets`, :class:`ForeignFileError`, exit code 2)
unless the caller passes ``overwrite=True`` (the CLI's ``--overwrite``); a directory in the
way is refused even then.

The commit is one step
----------------------
Each file is written under its final name into a staging directory inside the output
directory (same file system; :data:`STAGING_PREFIX`), flushed, and checked. Under an
exclusive ``flock`` of the output directory, with SIGINT / SIGTERM / SIGHUP held back, every
target is checked again, the files the commit replaces or removes are hard-linked into the
staging directory (their backups: the final names never disappear), a journal is written,
the new files are renamed into place (``summary.json`` and then the manifest last) and the
journal is marked done. Any failure rolls every name back from the backups; the message says
so, and says which names could not be restored if that ever fails.

Leftovers
---------
A staging directory records its owner (pid, its start time, host). The next commit into the
same directory (and :func:`check_targets`) finds those of dead processes: one whose journal
was not marked done is rolled back, then each is removed. A live concurrent run's staging
directory is never touched. Probe files (:func:`probe_directory`) carry their pid too.
Leftovers of releases before the manifest (``.robots_nash-staging.*.tmp`` directories and
``.<output name>.<random>.tmp`` files, no owner) are removed once they are an hour old.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import secrets
import shutil
import signal
import socket
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from ..errors import RobotsNashError

__all__ = ["COMMANDS", "FORMAT", "LEGACY_AGE_S", "MANIFEST", "PROBE_BYTES", "PROBE_PREFIX", "STAGING_PREFIX",
           "ForeignFileError", "OutputWriteError", "Staging", "check_targets", "clean_leftovers", "commit_staging",
           "held_signals", "owned_files", "probe_directory", "read_manifest"]

#: The manifest's file name in an output directory.
MANIFEST = ".robots_nash-manifest.json"
#: ``format`` of a manifest (recognised only with this value).
FORMAT = "robots_nash output manifest"
#: Prefix of staging directories, ``.robots_nash-staging.<pid>.<random>``.
STAGING_PREFIX = ".robots_nash-staging."
#: Prefix of probe files, ``.robots_nash-probe.<pid>.<random>.tmp``.
PROBE_PREFIX = ".robots_nash-probe."
#: Bytes :func:`probe_directory` writes (and removes) to check that a directory takes files.
PROBE_BYTES = 4096
#: Age (s) after which ownerless leftovers of earlier releases are removed.
LEGACY_AGE_S = 3600.0
#: The commands whose files a manifest tracks separately.
COMMANDS = ("run", "compare", "sweep", "bench", "api")
#: Signals held back while a commit moves files.
HELD_SIGNALS = tuple(s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)

_UMASK = os.umask(0)
os.umask(_UMASK)
_LEGACY_TEMP = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}\.tmp$")


class OutputWriteError(RobotsNashError, OSError):
    """Writing the outputs failed (disk full, permissions...); the directory was rolled back.

    An :class:`OSError` too, with the ``errno`` of the original error.

    Attributes
    ----------
    directory : pathlib.Path
        The output directory.
    reason : OSError
        The error of the operating system.
    unrestored : list of str
        Names that could not be rolled back (empty: the directory is as it was).
    """

    def __init__(self, directory: Path, reason: OSError, unrestored: Sequence[str] = ()):
        self.directory, self.reason, self.unrestored = Path(directory), reason, list(unrestored)
        what = reason.strerror or str(reason)
        where = f" ({reason.filename})" if getattr(reason, "filename", None) else ""
        code = errno.errorcode.get(reason.errno, reason.errno) if reason.errno else "?"
        if self.unrestored:
            kept = "; could NOT restore " + ", ".join(self.unrestored) + " (their earlier versions are in the "
            kept += f"{STAGING_PREFIX}* directory there)"
        else:
            kept = "; the directory was left as it was (no file of this run, no temporary file)"
        self.message = f"{directory}: could not write the outputs: {what}{where} [{code}]{kept}"
        super().__init__(reason.errno, self.message)

    def __str__(self) -> str:
        return self.message


class ForeignFileError(RobotsNashError, FileExistsError):
    """A name the command must write holds a file the program did not write (exit code 2).

    Attributes
    ----------
    directory : pathlib.Path
        The output directory.
    names : list of str
        The colliding names.
    why : dict
        Name -> why it is not the program's (``"not in the manifest"``, ``"changed since written"``,
        ``"a directory"``...).
    """

    def __init__(self, directory: Path, why: dict[str, str]):
        self.directory, self.why = Path(directory), dict(why)
        self.names = sorted(self.why)
        items = "; ".join(f"{Path(directory) / n} ({w})" for n, w in sorted(self.why.items()))
        hard = any(w.startswith("a directory") or w.startswith("a symbolic") for w in self.why.values())
        fix = ("move them away or choose another --out" if hard else
               "pass --overwrite to replace them, or choose another --out")
        self.message = (f"{directory}: expected names this command may write, got files robots_nash did not "
                        f"write: {items}; {fix} (nothing was written)")
        super().__init__(errno.EEXIST, self.message)

    def __str__(self) -> str:
        return self.message


# ---- signals -------------------------------------------------------------------------------------
@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """Hold SIGINT / SIGTERM / SIGHUP until the block is done, then deliver the first one that came.

    Python runs signal handlers in the main thread whichever thread the OS picked, so
    swapping the handlers (rather than masking the main thread) holds them reliably in a
    process with native worker threads (BLAS, MuJoCo). Off the main thread: no effect.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    arrived: list[int] = []
    old = {sig: signal.getsignal(sig) for sig in HELD_SIGNALS}
    for sig in old:
        signal.signal(sig, lambda signum, frame: arrived.append(signum))
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        if arrived:
            signal.raise_signal(arrived[0])  # now handled as it would have been


@contextlib.contextmanager
def _locked(directory: Path) -> Iterator[None]:
    """An exclusive ``flock`` of ``directory`` (concurrent commits into it take turns)."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


# ---- the manifest --------------------------------------------------------------------------------
def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _stamp(path: Path) -> dict:
    return {"bytes": path.stat().st_size, "sha256": _digest(path)}


def read_manifest(directory: str | Path) -> dict[str, dict[str, dict]]:
    """``{command: {name: {"bytes", "sha256"}}}`` of ``directory``'s manifest; ``{}`` when there is
    none, or the file there is not a manifest this program wrote."""
    path = Path(directory) / MANIFEST
    try:
        if path.is_symlink() or not path.is_file():
            return {}
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("commands"), dict):
        return {}
    out = {}
    for cmd, files in data["commands"].items():
        if isinstance(files, dict):
            out[str(cmd)] = {str(n): s for n, s in files.items() if isinstance(s, dict)}
    return out


def _manifest_is_foreign(directory: Path) -> bool:
    """A file named like the manifest that is not one (the user's): never replaced."""
    path = directory / MANIFEST
    return os.path.lexists(path) and not read_manifest(directory)


def _is_owned(directory: Path, name: str, stamp: dict | None) -> str | None:
    """None if ``directory / name`` is the file the manifest's ``stamp`` describes, else why not."""
    path = directory / name
    if path.is_symlink():
        return "a symbolic link"
    if path.is_dir():
        return "a directory"
    if not path.is_file():
        return "not a regular file"
    if stamp is None:
        return "not in the manifest"
    st = path.stat()
    if st.st_size != stamp.get("bytes") or _digest(path) != stamp.get("sha256"):
        return "changed since robots_nash wrote it"
    return None


def owned_files(directory: str | Path, command: str) -> list[str]:
    """The names of ``command``'s files in ``directory`` that are still as it wrote them."""
    d = Path(directory)
    files = read_manifest(d).get(command, {})
    return sorted(n for n, s in files.items() if os.path.lexists(d / n) and _is_owned(d, n, s) is None)


def _conflicts(directory: Path, names: Iterable[str], overwrite: bool) -> dict[str, str]:
    listed = {}
    for files in read_manifest(directory).values():
        listed.update(files)
    why = {}
    for name in names:
        if not os.path.lexists(directory / name):
            continue
        reason = _is_owned(directory, name, listed.get(name))
        if reason is None:
            continue
        if reason in ("a directory", "a symbolic link", "not a regular file") or not overwrite:
            why[name] = reason
    if _manifest_is_foreign(directory) and not overwrite:
        why[MANIFEST] = "not a robots_nash manifest"
    return why


def check_targets(directory: str | Path, names: Iterable[str], *, overwrite: bool = False) -> None:
    """Refuse, before any work, names in ``directory`` that hold files the program did not write.

    Also removes the leftovers of dead runs there (:func:`clean_leftovers`). A directory that
    does not exist yet is fine.

    Raises
    ------
    ForeignFileError
        The colliding names and why (with ``overwrite``, only directories, symbolic links and
        other non-regular files are refused).
    """
    d = Path(directory)
    if not d.is_dir():
        return
    with contextlib.suppress(OSError):
        with _locked(d):
            clean_leftovers(d)
    why = _conflicts(d, names, overwrite)
    if why:
        raise ForeignFileError(d, why)


# ---- leftovers -----------------------------------------------------------------------------------
def _start_ticks(pid: int) -> int | None:
    """The start time of process ``pid`` in clock ticks since boot (Linux), else None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])


def _alive(owner: dict) -> bool:
    """Whether the process that made a staging directory still runs (unknown hosts: yes)."""
    if owner.get("host") != socket.gethostname():
        return True
    pid = owner.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    ticks = _start_ticks(pid)
    return ticks is None or owner.get("start") is None or ticks == owner.get("start")


def _read_json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def clean_leftovers(directory: str | Path) -> list[str]:
    """Remove what dead runs left in ``directory`` (see the module docstring); returns the names removed.

    Call with the directory locked. A dead run's journal that was not marked done is rolled
    back first, so the directory holds the older run, whole.
    """
    d, removed, now = Path(directory), [], time.time()
    for entry in sorted(d.iterdir()) if d.is_dir() else ():
        name = entry.name
        if name.startswith(STAGING_PREFIX) and entry.is_dir() and not entry.is_symlink():
            owner = _read_json(entry / "owner.json")
            if owner is None:  # a release before the manifest: no owner; only when old
                if now - entry.stat().st_mtime < LEGACY_AGE_S:
                    continue
            elif _alive(owner):
                continue
            else:
                journal = _read_json(entry / "journal.json")
                if journal is not None:
                    _roll_back(d, entry, journal)
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(name)
        elif name.startswith(PROBE_PREFIX) and entry.is_file():
            pid = name[len(PROBE_PREFIX):].split(".", 1)[0]
            if pid.isdigit() and not _alive({"pid": int(pid), "host": socket.gethostname()}):
                entry.unlink(missing_ok=True)
                removed.append(name)
        elif (m := _LEGACY_TEMP.match(name)) and m["name"] in LEGACY_OUTPUT_NAMES and entry.is_file() \
                and now - entry.stat().st_mtime >= LEGACY_AGE_S:
            entry.unlink(missing_ok=True)
            removed.append(name)
    return removed


#: The output names whose ``.<name>.<random>.tmp`` temporaries releases before the manifest left
#: beside them: what those releases wrote, fixed (no later output name can have such a leftover).
LEGACY_OUTPUT_NAMES = frozenset({
    "bench.json", "bench.md", "broadcasts.png", "compare.json", "compare.md", "compare.png", "error.png",
    "events.csv", "events.png", "final.png", "graph.png", "pareto.png", "poster.png", "strategies.png",
    "summary.json", "sweep.json", "sweep.md", "table.md", "trajectory.npz", "video.gif", "video.mp4"})


# ---- staging -------------------------------------------------------------------------------------
class Staging:
    """A staging directory inside ``directory``: ``files/`` holds the new files under their final
    names, ``backup/`` the files a commit replaces, ``owner.json`` who made it."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        start = _start_ticks(os.getpid())
        self.path = Path(self.directory / f"{STAGING_PREFIX}{os.getpid()}.{secrets.token_hex(4)}")
        self.done = False
        self.path.mkdir()
        try:
            (self.path / "owner.json").write_text(json.dumps(
                {"pid": os.getpid(), "start": start, "host": socket.gethostname()}) + "\n")
            self.files = self.path / "files"
            self.backup = self.path / "backup"
            self.files.mkdir()
            self.backup.mkdir()
        except BaseException:
            shutil.rmtree(self.path, ignore_errors=True)
            raise

    def file(self, name: str) -> Path:
        """Where the new ``name`` is written (the final name inside ``files/``)."""
        return self.files / name

    def remove(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def _create(path: Path) -> None:
    """Create ``path`` empty with the usual permissions (umask)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    os.close(fd)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _backup(final: Path, to: Path) -> None:
    """Keep ``final``'s current file at ``to`` without its name disappearing (a hard link), else move it."""
    try:
        os.link(final, to)
    except OSError:
        os.replace(final, to)


def _roll_back(directory: Path, staging: Path, journal: dict) -> list[str]:
    """Undo a commit that did not finish: names moved in are removed, backups go back; returns the
    names that could not be restored."""
    failed = []
    for name in journal.get("writes", []):
        if not (staging / "files" / name).exists() and not (staging / "backup" / name).exists():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(directory / name)  # it was new: no earlier file to restore
    for name in journal.get("backed_up", []):
        src = staging / "backup" / name
        if src.exists():
            try:
                os.replace(src, directory / name)
            except OSError:
                failed.append(name)
    return failed


def _manifest_text(directory: Path, command: str, stamps: dict[str, dict], drop: Iterable[str],
                   extend: bool) -> str:
    commands = read_manifest(directory)
    kept = commands.get(command, {}) if extend else {}
    commands[command] = dict(sorted({**kept, **stamps}.items()))
    for cmd in list(commands):
        if cmd != command:
            commands[cmd] = {n: s for n, s in commands[cmd].items() if n not in stamps and n not in drop}
        if not commands[cmd]:
            del commands[cmd]
    return json.dumps({"format": FORMAT, "version": 1, "commands": dict(sorted(commands.items()))},
                      indent=1) + "\n"


def commit_staging(staging: Staging, command: str, order: Sequence[str], *, overwrite: bool = False,
                   extend: bool = False) -> list[str]:
    """Move the staged files of ``order`` into place in one step (see the module docstring).

    ``order`` lists the names to write, in the order of their moves (the manifest goes last).
    The earlier files of ``command`` that this commit does not write are removed when they are
    still the program's, unless ``extend`` (the files are added to ``command``'s). Returns the
    names removed.

    Raises
    ------
    ForeignFileError
        A target holds a file the program did not write (nothing moved).
    OutputWriteError
        An :class:`OSError` during the moves; every name was rolled back (or ``unrestored`` says
        which could not be).
    """
    d = staging.directory
    with _locked(d):
        clean_leftovers(d)
        why = _conflicts(d, order, overwrite)
        if why:
            raise ForeignFileError(d, why)
        writes = list(order)
        stale = [] if extend else [n for n in owned_files(d, command) if n not in writes]
        stamps = {n: _stamp(staging.file(n)) for n in writes}
        for n in writes:
            _fsync(staging.file(n))
        manifest = staging.file(MANIFEST)
        manifest.write_text(_manifest_text(d, command, stamps, stale, extend), encoding="utf-8")
        _fsync(manifest)
        writes.append(MANIFEST)
        backed = [n for n in [*writes, *stale] if os.path.lexists(d / n)]
        journal = staging.path / "journal.json"
        journal.write_text(json.dumps({"writes": writes, "backed_up": backed}) + "\n")
        _fsync(journal)
        with held_signals():
            try:
                for n in backed:
                    _backup(d / n, staging.backup / n)
                for n in writes:
                    os.replace(staging.file(n), d / n)
                for n in stale:
                    os.unlink(d / n)
                os.replace(journal, staging.path / "done.json")
                staging.done = True
            except OSError as exc:
                failed = _roll_back(d, staging.path, {"writes": writes, "backed_up": backed})
                if not failed:
                    staging.remove()
                raise OutputWriteError(d, exc, failed) from exc
            staging.remove()
    return stale


# ---- probing -------------------------------------------------------------------------------------
def probe_directory(directory: str | Path) -> None:
    """Check that files can be written in ``directory``, changing nothing.

    Missing directories are created for the check and removed again; a probe file of
    :data:`PROBE_BYTES` bytes (named with this process's pid, so that a killed probe is found
    as a leftover) is written, flushed and removed.

    Raises
    ------
    OSError
        Why not: a component is a regular file or a dangling symbolic link
        (``NotADirectoryError``), no permission, read-only or full file system...
    """
    d = Path(directory)
    for q in (d, *d.parents):
        if q.is_symlink() and not q.exists():
            raise NotADirectoryError(errno.ENOENT, "a dangling symbolic link", str(q))
        if q.exists() and not q.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, "an existing file, not a directory", str(q))
    created = [q for q in (d, *d.parents) if not q.exists()][::-1]  # outermost first
    made: list[Path] = []
    try:
        for q in created:
            q.mkdir()
            made.append(q)
        probe = d / f"{PROBE_PREFIX}{os.getpid()}.{secrets.token_hex(4)}.tmp"
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, b"\0" * PROBE_BYTES)
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    finally:
        for q in reversed(made):
            with contextlib.suppress(OSError):
                q.rmdir()
