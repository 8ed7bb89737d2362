"""Run a stage function in a child Python process, exchanging plain arrays through .npz files.

Netgen and FreeCAD each carry their own OpenCASCADE, and a mesher crash must not take FreeCAD
or the CLI down: Netgen work goes through :func:`run_in_child`. The child runs
``python -m cityseam.core.child MODULE:FUNCTION IN.npz OUT.npz``; FUNCTION takes a dict of numpy
arrays (plus a JSON-able dict under "params") and returns a dict of numpy arrays and a JSON-able
"info". Progress lines the child prints as ``PROGRESS <fraction> <message>`` reach ``progress``.
"""
from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from .model import CancelToken, Cancelled, CitySeamError, no_progress

# the folder that holds the cityseam package (lib/ in a checkout): the child's PYTHONPATH
LIB_DIR = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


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


def run_in_child(target: str, arrays: dict, params: dict, progress=no_progress,
                 cancel: CancelToken | None = None, timeout: float | None = None,
                 workdir: str | None = None) -> tuple[dict, dict]:
    """Run ``target`` ("package.module:function") in a child process; return (arrays, info).

    Raises CitySeamError with the child's last output lines when it fails or crashes,
    Cancelled when ``cancel`` is set (the child is killed).
    """
    own_tmp = workdir is None
    workdir = workdir or tempfile.mkdtemp(prefix="cityseam-child-")
    inp = os.path.join(workdir, "in.npz")
    out = os.path.join(workdir, "out.npz")
    np.savez(inp, __params__=np.frombuffer(json.dumps(params).encode(), dtype=np.uint8), **arrays)
    lib = LIB_DIR
    env = dict(os.environ)
    env["PYTHONPATH"] = lib + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen([python_executable(), "-u", "-m", "cityseam.core.child", target, inp, out],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            cwd=workdir)
    tail: list[str] = []
    start = time.monotonic()
    try:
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
        if rc != 0 or not os.path.exists(out):
            raise CitySeamError(f"{target} failed in its child process (exit code {rc}):\n" + "\n".join(tail))
        with np.load(out, allow_pickle=False) as z:
            result = {k: z[k] for k in z.files if k != "__info__"}
            info = json.loads(bytes(z["__info__"]).decode()) if "__info__" in z.files else {}
        info.setdefault("log", tail)
        return result, info
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if own_tmp:
            import shutil
            shutil.rmtree(workdir, ignore_errors=True)


def report_progress(fraction: float, message: str) -> None:
    """Called inside a child job: send a progress line to the parent."""
    print(f"PROGRESS {fraction:.4f} {message}", flush=True)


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
    raise SystemExit(_main(sys.argv[1:]))
