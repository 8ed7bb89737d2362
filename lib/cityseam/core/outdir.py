"""The output folder of a run: one run at a time, outputs staged and replaced whole, nothing of the
user's deleted.

A run (:func:`cityseam.pipeline.run`) works like this:

1. :meth:`OutputDir.lock` takes an exclusive lock on ``OUT/.cityseam.lock`` (``fcntl.flock``: the
   kernel releases it when the process ends, however it ends). A second run into the same folder
   gets a CitySeamError naming the folder and the process that holds it.
2. Every output is written into a fresh staging folder ``OUT/.cityseam-staging-<pid>/``. Staging
   folders of runs that died (their pid is not alive, and we hold the lock) are removed first:
   CitySeam made them, nothing else has that name.
3. :meth:`OutputDir.commit` moves the staged outputs into ``OUT``, report.json last. A file
   replaces the file of the same name. A folder (an OpenFOAM case) replaces the folder of the same
   name only when that folder holds nothing but what CitySeam wrote into it (its ``.cityseam-files``
   manifest, see :func:`cityseam.core.io_util.atomic_dir`); otherwise (a solved case with time
   folders and logs, or any file a user put there) the old folder is moved aside to
   ``NAME.previous-YYYYmmdd-HHMMSS`` and the report says so.
4. Outputs that the previous run listed in its report.json and this run does not write are
   CitySeam's own and stale: files are removed, folders are removed or moved aside by the same
   rule as in 3. Either way the report lists them ("stale_outputs").

A failed or cancelled run commits what it staged (rejected.geojson and report.html say why it
failed) but removes nothing: its report.json (status failed or cancelled) lists the earlier run's
other outputs under "previous_outputs", so that no file in the folder is unaccounted for. A run
that is killed commits nothing: the folder stays as the previous run left it.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import time

from .child import pid_alive
from .io_util import MANIFEST, replace_path
from .model import CitySeamError

LOCK_NAME = ".cityseam.lock"
STAGING_PREFIX = ".cityseam-staging-"
REPORT = "report.json"


class OutputDir:
    """The output folder ``path`` of one run (see the module docstring). Use as a context manager:
    the lock is held and the staging folder exists inside the ``with`` block."""

    def __init__(self, path: str):
        self.path = os.path.abspath(path)
        self.staging = os.path.join(self.path, f"{STAGING_PREFIX}{os.getpid()}")
        self._lock_fd: int | None = None
        self.moved_aside: list[dict] = []
        self.stale: list[dict] = []

    # -- the lock and the staging folder

    def __enter__(self) -> OutputDir:
        self._prepare_folder()
        self.lock()
        try:
            self._remove_dead_staging()
            os.makedirs(self.staging)
        except BaseException:
            self.unlock()
            raise
        return self

    def __exit__(self, *exc) -> None:
        shutil.rmtree(self.staging, ignore_errors=True)
        self.unlock()

    def _prepare_folder(self) -> None:
        if os.path.exists(self.path) and not os.path.isdir(self.path):
            raise CitySeamError(f"--out {self.path}: exists and is not a folder")
        try:
            os.makedirs(self.path, exist_ok=True)
        except OSError as exc:
            raise CitySeamError(f"--out {self.path}: cannot create the output folder ({exc.strerror})") from None
        if not os.access(self.path, os.W_OK | os.X_OK):
            raise CitySeamError(f"--out {self.path}: the output folder is not writable")

    def lock(self) -> None:
        """Take the folder's lock or raise CitySeamError naming the run that holds it."""
        import fcntl

        lock_path = os.path.join(self.path, LOCK_NAME)
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise CitySeamError(f"--out {self.path}: cannot create the lock file ({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = ""
            try:
                holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
            except OSError:
                pass
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise CitySeamError(f"--out {self.path}: another cityseam run is writing into this folder"
                                    + (f" ({holder})" if holder else "")
                                    + "; wait for it to finish or choose another --out") from None
            raise CitySeamError(f"--out {self.path}: cannot lock the output folder ({exc.strerror})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}, started {time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # releases the flock; the file stays (removing it would race)
            self._lock_fd = None

    def _remove_dead_staging(self) -> None:
        for name in os.listdir(self.path):
            if not name.startswith(STAGING_PREFIX):
                continue
            pid = name[len(STAGING_PREFIX):]
            if pid.isdigit() and (int(pid) == os.getpid() or not pid_alive(int(pid))):
                shutil.rmtree(os.path.join(self.path, name), ignore_errors=True)

    # -- what the previous run wrote

    def previous_outputs(self) -> list[str]:
        """The outputs (absolute paths, still present) that the previous run's report.json lists."""
        try:
            with open(os.path.join(self.path, REPORT), encoding="utf-8") as fh:
                rep = json.load(fh)
        except (OSError, ValueError):
            return []
        listed = list(rep.get("outputs") or []) + list(rep.get("previous_outputs") or [])
        out = []
        for p in listed:
            if not isinstance(p, str):
                continue
            full = os.path.abspath(os.path.join(self.path, p))
            # only names directly in this folder: a report is never a licence to touch anything else
            if os.path.dirname(full) == self.path and os.path.basename(full) != REPORT and os.path.lexists(full):
                out.append(full)
        return sorted(set(out))

    # -- the end of a run

    def final_path(self, staged: str) -> str:
        """Where a path inside the staging folder ends up in the output folder."""
        rel = os.path.relpath(os.path.abspath(staged), self.staging)
        return os.path.join(self.path, rel)

    def commit(self, report_writer, finished: bool = True) -> list[str]:
        """Move the staged outputs into the folder, then write report.json with ``report_writer(path,
        outputs, previous)``; returns the outputs' final paths (report.json last).

        finished: the run ended well, so the previous run's outputs that this run did not write are
        stale and go (see the module docstring). After a failure they stay, and ``previous`` (passed
        to the writer) lists them, so that the report accounts for every output in the folder.
        """
        previous = self.previous_outputs()
        names = sorted(n for n in os.listdir(self.staging) if n != REPORT)
        finals = []
        for name in names:
            moved = replace_path(os.path.join(self.staging, name), os.path.join(self.path, name))
            if moved:
                self.moved_aside.append({"path": os.path.join(self.path, name), "moved_to": moved,
                                         "why": "it held files CitySeam did not write (results or logs)"})
            finals.append(os.path.join(self.path, name))
        written = set(finals)
        kept = [p for p in previous if p not in written]
        if not finished:
            report_path = os.path.join(self.path, REPORT)
            report_writer(report_path, finals, kept)
            return finals + [report_path]
        for old in kept:
            entry = {"path": old}
            if os.path.isdir(old) and not os.path.islink(old):
                moved = _aside_or_remove(old)
                entry["action"] = f"moved to {moved}" if moved else "removed"
                if moved:
                    self.moved_aside.append({"path": old, "moved_to": moved,
                                             "why": "stale (not written by this run) and it held files CitySeam "
                                                    "did not write"})
            else:
                os.unlink(old)
                entry["action"] = "removed"
            self.stale.append(entry)
        report_path = os.path.join(self.path, REPORT)
        report_writer(report_path, finals, [])
        return finals + [report_path]


def _aside_or_remove(path: str) -> str | None:
    """Remove a folder CitySeam wrote whole; move aside (and return the new path) one with other files."""
    from .io_util import move_aside, owned_whole

    if owned_whole(path):
        shutil.rmtree(path)
        return None
    return move_aside(path)


__all__ = ["LOCK_NAME", "MANIFEST", "OutputDir", "STAGING_PREFIX"]
