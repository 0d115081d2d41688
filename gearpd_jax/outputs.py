"""Output paths: checked before a run starts, written by one process at a time, never lost.

Every command checks each output path and format before anything is computed (a one-line
``ValueError`` naming the option), so that a wrong ``--out`` or ``--plot`` costs nothing. A file
that several runs append to (``gearpd cases`` rows, ``gearpd sweep`` CSV) is held under an
exclusive lock for the whole run: a second writer is refused with the first one's process id
instead of computing and writing every case twice. When writing a computed result fails anyway
(a full disk, a directory removed during the run), :func:`save_fallback` keeps it in a fresh
temporary directory and says where.
"""

from __future__ import annotations

import contextlib
import csv
import fnmatch
import json
import os
import socket
import sys
import tempfile
import time

PLOT_SUFFIXES = (".png", ".pdf", ".svg")
# What ``gearpd simulate --out DIR`` writes: a rerun into DIR replaces exactly these.
SIMULATE_FILES = ("result.json", "energy.csv", "particles_*.vtk")
OPTIMIZE_FILES = ("result.json", "iterates.jsonl")
CASES_SUFFIXES = (".jsonl", ".json")
SWEEP_SUFFIXES = (".csv",)
SWEEP_KEY_COLUMNS = ("rpm", "diameter_mm", "dissipated_per_cycle_J")


def _writable_dir(path: str, flag: str, what: str) -> None:
    """``path`` (a directory that will hold an output) exists or can be created, and is writable."""
    probe = os.path.abspath(path)
    while not os.path.exists(probe):  # the nearest existing ancestor decides
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise ValueError(f"{flag}: cannot create {what} {path!r}: {probe!r} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{flag}: cannot write {what} {path!r}: directory {probe!r} is not writable")


def owned_files(directory: str, patterns) -> list[str]:
    """The files in ``directory`` that match ``patterns`` (what a command writes there)."""
    if not os.path.isdir(directory):
        return []
    return sorted(f for f in os.listdir(directory)
                  if any(fnmatch.fnmatch(f, p) for p in patterns))


def check_out_dir(path, flag: str = "--out", *, patterns=SIMULATE_FILES,
                  overwrite: bool = False) -> None:
    """``path`` can take this command's output directory.

    It must not be a file, must be creatable and writable, and must not hold an earlier run's
    files (``patterns``) unless ``overwrite`` (then :func:`clear_owned` removes them before
    writing, so no stale snapshot of the earlier run stays beside the new ones).
    """
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"{flag}: {path!r} exists and is a file; expected a directory")
    _writable_dir(path, flag, "directory")
    old = owned_files(path, patterns)
    if old and not overwrite:
        more = f" and {len(old) - 3} more" if len(old) > 3 else ""
        raise ValueError(f"{flag}: {path!r} already holds an earlier run's output "
                         f"({', '.join(old[:3])}{more}); add --overwrite to replace it, or choose "
                         "another directory")


def clear_owned(directory: str, patterns=SIMULATE_FILES) -> None:
    for f in owned_files(directory, patterns):
        os.remove(os.path.join(directory, f))


def check_plot_path(path, flag: str = "--plot") -> None:
    """``path`` is a figure file (.png, .pdf, .svg) that can be written."""
    path = os.fspath(path)
    if not path.lower().endswith(PLOT_SUFFIXES):
        raise ValueError(f"{flag}: expected a file ending in {', '.join(PLOT_SUFFIXES)}, got {path!r}")
    if os.path.isdir(path):
        raise ValueError(f"{flag}: {path!r} is a directory; expected a figure file")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ValueError(f"{flag}: directory {parent!r} does not exist")
    if not os.access(parent, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise ValueError(f"{flag}: cannot write {path!r} (no permission)")


def check_result_file(path, flag: str = "--out") -> None:
    """``path`` is a result file (e.g. a benchmark's JSON) that can be written: checked before a
    long run, so a typo in the name does not cost the run."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{flag}: {path!r} is a directory; expected a file")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ValueError(f"{flag}: directory {parent!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (os.path.exists(path)
                                                    and not os.access(path, os.W_OK)):
        raise ValueError(f"{flag}: cannot write {path!r} (no permission)")


def _first_line(path: str) -> str:
    with open(path, errors="replace") as fh:
        for line in fh:
            if line.strip():
                return line.strip()
    return ""


def file_kind(path: str) -> str | None:
    """What an existing output file holds: ``"cases"`` (JSON rows), ``"sweep"`` (the sweep CSV),
    ``"empty"``, or None (something else)."""
    first = _first_line(path)
    if not first:
        return "empty"
    if first.startswith(("{", "[")):
        try:
            obj = json.loads(first)
        except json.JSONDecodeError:  # a multi-line JSON list, or a row cut by a killed write
            return "cases"
        row = obj[0] if isinstance(obj, list) and obj else obj
        return "cases" if isinstance(row, dict) and ("config" in row or "n_particles" in row) else None
    header = next(csv.reader([first]))
    return "sweep" if all(c in header for c in SWEEP_KEY_COLUMNS) else None


_KINDS = {"cases": ("a gearpd cases rows file", CASES_SUFFIXES),
          "sweep": ("a gearpd sweep CSV", SWEEP_SUFFIXES)}


def check_out_file(path, kind: str, flag: str = "--out") -> None:
    """``path`` can take (or resume) an output file of ``kind`` (``"cases"`` or ``"sweep"``).

    Refused: a directory, an unwritable place, a name ending like the other kind's files, and an
    existing file that holds something else (appending to it would mix two formats).
    """
    path = os.fspath(path)
    what, suffixes = _KINDS[kind]
    if os.path.isdir(path):
        raise ValueError(f"{flag}: {path!r} is a directory; expected {what} (e.g. "
                         f"{os.path.join(path, 'rows' + suffixes[0])!r})")
    other = [s for k, (_, sfx) in _KINDS.items() if k != kind for s in sfx]
    if path.lower().endswith(tuple(other)):
        raise ValueError(f"{flag}: {path!r} is named like another kind of file; {what} ends in "
                         f"{' or '.join(suffixes)}")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ValueError(f"{flag}: directory {parent!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{flag}: cannot write {path!r}: directory {parent!r} is not writable")
    if os.path.exists(path):
        if not os.access(path, os.W_OK):
            raise ValueError(f"{flag}: cannot append to {path!r} (no permission)")
        found = file_kind(path)
        if found not in (kind, "empty"):
            desc = _KINDS[found][0] if found in _KINDS else "something else"
            raise ValueError(f"{flag}: {path!r} holds {desc}, not {what}; choose another file")


@contextlib.contextmanager
def exclusive_writer(path, flag: str = "out"):
    """Hold an exclusive lock on ``path`` (through ``path.lock``) while the block writes it.

    A second process that asks for the same file gets a ``ValueError`` naming ``flag`` and the
    process that holds it. The lock is the kernel's (``flock``): it goes with the process, so a
    killed run leaves no stale lock, only the small ``.lock`` file, which is removed on release.
    """
    import fcntl  # noqa: PLC0415 (POSIX; Windows has no gearpd native path either)

    lock = os.fspath(path) + ".lock"
    while True:
        fh = open(lock, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise ValueError(f"{flag}: {os.fspath(path)!r} is being written by {holder}; wait for "
                             "it to finish or write to another file") from None
        try:  # the lock file may have been removed by the holder just before we locked it
            same = os.fstat(fh.fileno()).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        fh.close()
    fh.seek(0)
    fh.truncate()
    fh.write(f"gearpd process {os.getpid()} on {socket.gethostname()} since "
             f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n")
    fh.flush()
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.remove(lock)
        fh.close()


def save_fallback(write, name: str, error: Exception, log=None) -> str:
    """Call ``write(path)`` with a path in a fresh temporary directory after writing ``name``
    failed with ``error``; say where the output went. Returns the new path."""
    log = log or (lambda m: print(f"gearpd: {m}", file=sys.stderr))
    d = tempfile.mkdtemp(prefix="gearpd-")
    path = os.path.join(d, os.path.basename(os.path.normpath(name)) or "output")
    write(path)
    log(f"could not write {name} ({error}); saved it to {path} instead")
    return path


def write_or_fallback(path, write, log=None) -> tuple[str, bool]:
    """``write(path)``; if that raises an ``OSError``, :func:`save_fallback`. Returns (the path
    written, whether it is ``path``)."""
    try:
        write(path)
    except OSError as e:
        return save_fallback(write, path, e, log), False
    return os.fspath(path), True
