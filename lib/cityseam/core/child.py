"""Run a stage function in a child Python process, exchanging plain arrays through .npz files.

Netgen and FreeCAD each carry their own OpenCASCADE, and a mesher crash must not take FreeCAD
or the CLI down: Netgen work goes through :func:`run_in_child`. The child runs
``python -m cityseam.core.child MODULE:FUNCTION IN.npz OUT.npz``; FUNCTION takes a dict of numpy
arrays (plus a JSON-able dict under "params") and returns a dict of numpy arrays and a JSON-able
"info". Progress lines the child prints as ``PROGRESS <fraction> <message>`` reach ``progress``.

A child never outlives the process that started it. The parent passes its pid in
$CITYSEAM_CHILD_PARENT and keeps the write end of the child's stdin pipe open (it never writes).
The child then, first thing:

- asks Linux to SIGKILL it when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``); this works
  even while the job is inside C++ code that holds the GIL. The kernel ties it to the parent
  *thread* that started the child, which is the thread waiting in :func:`run_in_child`;
- exits at once if the parent died before that call (its parent pid is no longer the expected one);
- starts a watchdog thread that exits the process when the stdin pipe reaches end-of-file, i.e. when
  the parent is gone (the portable path, e.g. macOS; it needs the GIL, so a job stuck in C code that
  holds it is caught by the prctl alone);
- ignores SIGINT. The child stays in the parent's process group, so Ctrl-C in a terminal reaches
  both; the parent alone handles it (KeyboardInterrupt, the child killed, the temporary folder
  removed), and Ctrl-Z still suspends both.

Temporary folders are named ``cityseam-<kind>-<pid>-*`` (:func:`temp_prefix`) in the system temp
folder. They are removed on every exit the parent survives; those of a parent that was SIGKILLed
are removed by the next :func:`run_in_child` (:func:`remove_stale_temp_dirs`).
"""
from __future__ import annotations

import ctypes
import importlib
import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

from .model import Cancelled, CancelToken, CitySeamError, no_progress

# the folder that holds the cityseam package (lib/ in a checkout): the child's PYTHONPATH
LIB_DIR = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# the environment variable that carries the parent's pid to the child (unset: the child does not watch)
PARENT_ENV = "CITYSEAM_CHILD_PARENT"
# exit code of a child that found its parent gone (nobody reads it; tests do)
EXIT_ORPHANED = 3
# the kinds of temporary folder CitySeam makes: cityseam-<kind>-<pid>-<mkdtemp suffix>
TEMP_KINDS = ("child", "netgen", "gmsh")
_TEMP_NAME = re.compile(r"cityseam-(?:" + "|".join(TEMP_KINDS) + r")-([0-9]+)-[a-z0-9_]+")
# a dead parent's folder is removed only once it has not changed for this long (seconds)
STALE_AFTER_S = 300.0
_PR_SET_PDEATHSIG = 1


def python_executable() -> str:
    """The Python that runs child jobs: $CITYSEAM_PYTHON, the checkout's .venv, or this interpreter."""
    env = os.environ.get("CITYSEAM_PYTHON")
    if env:
        return env
    root = os.path.dirname(LIB_DIR)
    venv = os.path.join(root, ".venv", "bin", "python")
    if os.path.exists(venv):
        return venv
    exe = os.path.basename(sys.executable).lower()
    if exe.startswith("python"):
        return sys.executable
    return "/usr/bin/python3"


def temp_prefix(kind: str = "child") -> str:
    """The name prefix of a temporary folder of this process: ``cityseam-<kind>-<pid>-``.

    ``kind`` is one of TEMP_KINDS. The pid lets :func:`remove_stale_temp_dirs` of a later run
    tell a live run's folder from one a SIGKILLed run left behind.
    """
    if kind not in TEMP_KINDS:
        raise ValueError(f"temporary folder kind {kind!r}: expected one of {', '.join(TEMP_KINDS)}")
    return f"cityseam-{kind}-{os.getpid()}-"


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (a zombie or another user's process counts as alive)."""
    if pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temp_dirs(tmpdir: str | None = None, older_than: float = STALE_AFTER_S) -> list[str]:
    """Remove the temporary folders that dead CitySeam processes left in ``tmpdir``; return their paths.

    A folder is removed only when all of these hold: its name is ``cityseam-<kind>-<pid>-<suffix>``
    with a kind of TEMP_KINDS (the names :func:`temp_prefix` makes; older names without a pid are
    never touched), it is a real folder (not a symlink) owned by this user, no process ``pid``
    exists, and it has not been modified for ``older_than`` seconds. ``tmpdir`` defaults to the
    system temp folder. Failures to remove are ignored: this is housekeeping, never an error.
    """
    tmpdir = tmpdir or tempfile.gettempdir()
    removed = []
    try:
        names = os.listdir(tmpdir)
    except OSError:
        return removed
    now = time.time()
    for name in names:
        m = _TEMP_NAME.fullmatch(name)
        if m is None:
            continue
        path = os.path.join(tmpdir, name)
        try:
            st = os.lstat(path)
        except OSError:
            continue
        if (not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or now - st.st_mtime < older_than
                or pid_alive(int(m.group(1)))):
            continue
        shutil.rmtree(path, ignore_errors=True)
        if not os.path.lexists(path):
            removed.append(path)
    return removed


def run_in_child(target: str, arrays: dict, params: dict, progress=no_progress,
                 cancel: CancelToken | None = None, timeout: float | None = None,
                 workdir: str | None = None) -> tuple[dict, dict]:
    """Run ``target`` ("package.module:function") in a child process; return (arrays, info).

    Raises CitySeamError with the child's last output lines when it fails or crashes,
    Cancelled when ``cancel`` is set (the child is killed).
    """
    remove_stale_temp_dirs()
    own_tmp = workdir is None
    workdir = workdir or tempfile.mkdtemp(prefix=temp_prefix("child"))
    proc = None
    try:
        inp = os.path.join(workdir, "in.npz")
        out = os.path.join(workdir, "out.npz")
        np.savez(inp, __params__=np.frombuffer(json.dumps(params).encode(), dtype=np.uint8), **arrays)
        env = dict(os.environ)
        env["PYTHONPATH"] = LIB_DIR + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        env[PARENT_ENV] = str(os.getpid())
        # stdin is the child's lifeline: this process holds the write end until the child is done
        proc = subprocess.Popen([python_executable(), "-u", "-m", "cityseam.core.child", target, inp, out],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, env=env, cwd=workdir)
        tail: list[str] = []
        start = time.monotonic()
        # the timeout also holds while the child prints nothing (a mesher stuck in one call)
        timer = threading.Timer(timeout, proc.kill) if timeout else None
        if timer is not None:
            timer.daemon = True
            timer.start()
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("PROGRESS "):
                _, frac, *msg = line.rstrip("\n").split(" ", 2)
                progress(msg[0] if msg else target, float(frac))
            else:
                tail = (tail + [line.rstrip("\n")])[-30:]
            if cancel is not None and cancel.cancelled:
                proc.kill()
                raise Cancelled("cancelled by the user")
            if timeout and time.monotonic() - start > timeout:
                proc.kill()
                raise CitySeamError(f"{target}: no result after {timeout:.0f} s (killed)")
        rc = proc.wait()
        if timer is not None:
            timer.cancel()
            if time.monotonic() - start > timeout:
                raise CitySeamError(f"{target}: no result after {timeout:.0f} s (killed)")
        if rc != 0 or not os.path.exists(out):
            raise CitySeamError(f"{target} failed in its child process (exit code {rc}):\n" + "\n".join(tail))
        with np.load(out, allow_pickle=False) as z:
            result = {k: z[k] for k in z.files if k != "__info__"}
            info = json.loads(bytes(z["__info__"]).decode()) if "__info__" in z.files else {}
        info.setdefault("log", tail)
        return result, info
    finally:
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            for pipe in (proc.stdin, proc.stdout):
                try:
                    pipe.close()
                except OSError:
                    pass
        if own_tmp:
            shutil.rmtree(workdir, ignore_errors=True)


def report_progress(fraction: float, message: str) -> None:
    """Called inside a child job: send a progress line to the parent."""
    print(f"PROGRESS {fraction:.4f} {message}", flush=True)


def _watch_parent_pipe(fd: int) -> None:
    """Watchdog thread of a child: end the process when the parent's pipe ``fd`` reaches end-of-file."""
    while True:
        try:
            if os.read(fd, 4096):
                continue  # the parent never writes; ignore anything that arrives
        except InterruptedError:
            continue
        except OSError:
            pass
        os._exit(EXIT_ORPHANED)


def _die_with_parent() -> None:
    """Child side, before anything else: make this process end when its parent does (see the module doc).

    Does nothing unless $CITYSEAM_CHILD_PARENT is set (by :func:`run_in_child`), so that running
    ``python -m cityseam.core.child`` by hand behaves as before.
    """
    expected = os.environ.pop(PARENT_ENV, "")
    if not expected.isdigit():
        return
    parent = int(expected)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    # the parent may have died between fork and prctl: then this process was re-parented already.
    # (A wrapper such as CITYSEAM_PYTHON=a shell script that does not exec is the parent instead;
    # that is fine as long as the expected parent lives.)
    if os.getppid() != parent and not pid_alive(parent):
        os._exit(EXIT_ORPHANED)
    # watch a private copy of the stdin pipe; jobs get /dev/null as stdin
    watch = os.dup(0)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    threading.Thread(target=_watch_parent_pipe, args=(watch,), name="cityseam-parent-watchdog",
                     daemon=True).start()


def _main(argv: list[str]) -> int:
    target, inp, out = argv
    mod_name, func_name = target.split(":")
    func = getattr(importlib.import_module(mod_name), func_name)
    with np.load(inp, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "__params__"}
        params = json.loads(bytes(z["__params__"]).decode())
    result = func(arrays, params)
    info = result.pop("info", {}) if isinstance(result, dict) else {}
    tmp = out + ".part.npz"
    np.savez(tmp, __info__=np.frombuffer(json.dumps(info).encode(), dtype=np.uint8), **result)
    os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    _die_with_parent()
    raise SystemExit(_main(sys.argv[1:]))
