"""Atomic output: every file CitySeam writes appears whole or not at all."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str):
    """Yield a temporary path beside ``path``; on success rename it over ``path``, on error delete it.

    For writers that need a file name (OpenCASCADE, GDAL, Netgen)::

        with atomic_path("out/a.step") as tmp:
            shape.exportStep(tmp)
    """
    path = os.path.abspath(path)
    d = os.path.dirname(path)
    os.makedirs(d, exist_ok=True)
    base, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=f".part{ext}", dir=d)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual permissions
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@contextlib.contextmanager
def atomic_open(path: str, mode: str = "w", **kwargs):
    """Open a temporary file beside ``path`` for writing; rename it over ``path`` when the block succeeds."""
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kwargs) as fh:
            yield fh


# the list of files CitySeam wrote into a folder (atomic_dir): a folder holding nothing else is CitySeam's
# to replace; one holding more (a solved OpenFOAM case: time folders, logs) is moved aside instead
MANIFEST = ".cityseam-files"


def _files_under(path: str) -> set[str]:
    out = set()
    for d, _dirs, files in os.walk(path):
        for f in files:
            out.add(os.path.relpath(os.path.join(d, f), path))
    return out


def write_manifest(path: str) -> None:
    """Record the files now under folder ``path`` as CitySeam's (``path/.cityseam-files``, one per line)."""
    files = sorted(_files_under(path) - {MANIFEST})
    with open(os.path.join(path, MANIFEST), "w", encoding="utf-8") as fh:
        fh.write("".join(f + "\n" for f in files))


def owned_whole(path: str) -> bool:
    """True when folder ``path`` holds only files its manifest lists (nothing a user or a solver added)."""
    try:
        with open(os.path.join(path, MANIFEST), encoding="utf-8") as fh:
            listed = {line.rstrip("\n") for line in fh if line.strip()}
    except OSError:
        return False
    return _files_under(path) - {MANIFEST} <= listed


def move_aside(path: str) -> str:
    """Rename ``path`` to ``path.previous-YYYYmmdd-HHMMSS`` (or -2, -3, ... when taken); return the new path."""
    stem = f"{path}.previous-{time.strftime('%Y%m%d-%H%M%S')}"
    new, k = stem, 1
    while os.path.lexists(new):
        k += 1
        new = f"{stem}-{k}"
    os.replace(path, new)
    return new


def replace_path(src: str, dst: str) -> str | None:
    """Move ``src`` (a file or folder) to ``dst``. An existing file is replaced; an existing folder is
    replaced when CitySeam wrote all of it (:func:`owned_whole`), else moved aside first. Returns the
    path the old folder was moved to, or None."""
    if not os.path.isdir(src) or os.path.islink(src):
        if os.path.isdir(dst) and not os.path.islink(dst):
            moved = move_aside(dst)
            os.replace(src, dst)
            return moved
        os.replace(src, dst)
        return None
    if not os.path.lexists(dst):
        os.replace(src, dst)
        return None
    if os.path.isdir(dst) and not os.path.islink(dst) and owned_whole(dst):
        old = tempfile.mkdtemp(prefix=f".{os.path.basename(dst)}.", suffix=".old", dir=os.path.dirname(dst))
        os.rmdir(old)
        os.replace(dst, old)
        os.replace(src, dst)
        shutil.rmtree(old, ignore_errors=True)
        return None
    moved = move_aside(dst)
    os.replace(src, dst)
    return moved


@contextlib.contextmanager
def atomic_dir(path: str):
    """Yield a temporary folder beside ``path``; on success it replaces ``path`` (e.g. an OpenFOAM case).

    The new folder gets a manifest of the files written into it (:data:`MANIFEST`). An existing
    folder at ``path`` is replaced only when it holds nothing but its own manifest's files; a folder
    with other files (a solved case's time folders and logs) is moved aside to
    ``path.previous-<time>`` instead (see :func:`replace_path`). Nothing else is ever deleted.
    """
    path = os.path.abspath(path)
    parent = os.path.dirname(path)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(path)}.", suffix=".part", dir=parent)
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
        write_manifest(tmp)
        replace_path(tmp, path)
    finally:
        if os.path.isdir(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
