"""Running the cases of a wind study: ``K`` at a time, each with its own Allrun (serial or MPI).

``solve_study(DIR, jobs=K)`` starts ``DIR/study/dir_NNN/Allrun`` for K cases at a time (K x
[case] processors must not exceed the machine's cores), follows each case's log.simpleFoam (the
iteration from "Time = " and the initial residuals from "Solving for X, Initial residual = "),
and writes ``DIR/study/report.json`` after every finished case: per case its status ("ok",
"failed", "cancelled"), iterations, first and final initial residuals per field, whether
residualControl was reached, the wall time, and for a failed case the tail of its log. A failed
case does not stop the others. On Ctrl-C (or SIGTERM through the CLI) every running case's process
group (bash, mpirun and the solver ranks) is terminated and the report says "cancelled".
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from collections.abc import Callable
from typing import Optional

from cityseam.core.io_util import atomic_open
from cityseam.core.model import CitySeamError

from .cases import case_dirs, load_study

_TIME = re.compile(r"^Time = ([0-9.eE+-]+)\s*$", re.M)
_RESID = re.compile(r"Solving for (\w+), Initial residual = ([0-9.eE+-]+)")
_CONVERGED = re.compile(r"SIMPLE solution converged in (\d+) iterations")
LOG_TAIL_LINES = 40


def parse_log(text: str) -> dict:
    """The state of a simpleFoam log: iterations, first/final initial residual per field, converged.

    Returns {"iterations": int (the last "Time = " value), "first": {field: residual}, "final":
    {field: residual}, "converged": residualControl reached, "ended": the solver printed "End"}.
    """
    times = _TIME.findall(text)
    first: dict[str, float] = {}
    final: dict[str, float] = {}
    for field, value in _RESID.findall(text):
        v = float(value)
        first.setdefault(field, v)
        final[field] = v
    it = int(float(times[-1])) if times else 0
    return {"iterations": it, "first": first, "final": final, "converged": bool(_CONVERGED.search(text)),
            "ended": bool(re.search(r"^End\s*$", text, re.M))}


def _tail(path: str, lines: int = LOG_TAIL_LINES) -> str:
    try:
        with open(path, errors="replace") as fh:
            return "".join(fh.readlines()[-lines:])
    except OSError:
        return ""


def _read(path: str) -> str:
    try:
        with open(path, errors="replace") as fh:
            return fh.read()
    except OSError:
        return ""


def _end_time(case: str) -> int:
    m = re.search(r"^endTime\s+(\d+);", _read(os.path.join(case, "system", "controlDict")), re.M)
    return int(m.group(1)) if m else 0


def _default_progress(name: str, iteration: int, total: int, residuals: dict) -> None:
    res = " ".join(f"{f} {residuals[f]:.2e}" for f in ("Ux", "Uy", "p", "k", "epsilon") if f in residuals)
    print(f"[{name}] {iteration}/{total} {res}".rstrip(), flush=True)


class _Case:
    def __init__(self, path: str, wind_from: float):
        self.path, self.wind_from = path, wind_from
        self.name = os.path.basename(path)
        self.proc: Optional[subprocess.Popen] = None
        self.t0 = 0.0
        self.total = _end_time(path)
        self.shown = -1
        self.out = None

    def start(self) -> None:
        self.out = open(os.path.join(self.path, "log.Allrun"), "w")
        self.t0 = time.perf_counter()
        # a new session: the case's bash, mpirun and ranks form one process group we can stop together
        self.proc = subprocess.Popen(["bash", "./Allrun"], cwd=self.path, stdout=self.out, stderr=subprocess.STDOUT,
                                     start_new_session=True)

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(wait)
                return
            except subprocess.TimeoutExpired:
                continue

    def result(self, status: Optional[str] = None) -> dict:
        log = _read(os.path.join(self.path, "log.simpleFoam"))
        state = parse_log(log)
        rc = self.proc.returncode if self.proc is not None else None
        if status is None:
            status = "ok" if rc == 0 and "FOAM FATAL" not in log else "failed"
        rep = {"case": self.name, "wind_from": self.wind_from, "status": status, "returncode": rc,
               "iterations": state["iterations"], "end_time": self.total, "converged": state["converged"],
               "first_residuals": state["first"], "final_residuals": state["final"],
               "wall_s": round(time.perf_counter() - self.t0, 2)}
        if status == "failed":
            logs = [os.path.join(self.path, f) for f in ("log.simpleFoam", "log.decomposePar", "log.checkMesh",
                                                       "log.reconstructPar", "log.Allrun")]
            named = re.search(r"see (log\.\w+)", _read(os.path.join(self.path, "log.Allrun")))
            newest = os.path.join(self.path, named.group(1)) if named else max(
                (p for p in logs if os.path.exists(p)), key=os.path.getmtime, default=None)
            rep["log"] = os.path.basename(newest) if newest else None
            rep["log_tail"] = _tail(newest) if newest else ""
        if self.out is not None:
            self.out.close()
            self.out = None
        return rep


def solve_study(outdir: str, jobs: Optional[int] = None, progress: Optional[Callable] = None,
                poll: float = 1.0, cores: Optional[int] = None, cancel=None) -> dict:
    """Run every case of the study in ``outdir``; write and return ``outdir/study/report.json``'s content.

    jobs: cases at a time (default: cores // processors, at least 1); jobs x processors must not
    exceed ``cores`` (default: the machine's). progress(name, iteration, end_time, residuals) is
    called when a case advances (default: a printed line per tenth of its iterations).
    cancel: a CancelToken checked every ``poll`` seconds; cancelling stops the running cases as Ctrl-C does.
    """
    from cityseam.export.openfoam_case import foam_bashrc

    meta = load_study(outdir)
    nproc = int(meta.get("processors", 1))
    cores = int(cores or os.cpu_count() or 1)
    jobs = int(jobs) if jobs else max(1, cores // nproc)
    if jobs < 1:
        raise CitySeamError(f"cityseam solve --jobs {jobs}: must be at least 1")
    if jobs * nproc > cores:
        raise CitySeamError(f"cityseam solve --jobs {jobs}: {jobs} cases x {nproc} processors ([case] processors) "
                            f"= {jobs * nproc} ranks is more than the {cores} cores here")
    if foam_bashrc() is None:
        raise CitySeamError("cityseam solve: OpenFOAM is not installed (no etc/bashrc found; "
                            "Debian package 'openfoam')")
    progress = progress or _default_progress
    queue = [_Case(p, d) for p, d in case_dirs(outdir, meta).items()]
    for c in queue:
        if not os.path.exists(os.path.join(c.path, "Allrun")):
            raise CitySeamError(f"{c.path}: not a CitySeam case (no Allrun)")
    report = {"study": os.path.join(outdir, "study"), "jobs": jobs, "processors": nproc, "status": "running",
              "cases": {}}
    path = os.path.join(outdir, "study", "report.json")
    t0 = time.perf_counter()
    running: list[_Case] = []
    try:
        while queue or running:
            while queue and len(running) < jobs:
                c = queue.pop(0)
                c.start()
                running.append(c)
            time.sleep(poll)
            if cancel is not None:
                cancel.check()
            for c in list(running):
                state = parse_log(_read(os.path.join(c.path, "log.simpleFoam")))
                step = max(1, c.total // 10)
                if state["iterations"] // step > c.shown:
                    c.shown = state["iterations"] // step
                    progress(c.name, state["iterations"], c.total, state["final"])
                if c.proc.poll() is not None:
                    running.remove(c)
                    rep = c.result()
                    report["cases"][c.name] = rep
                    progress(c.name, rep["iterations"], c.total, dict(rep["final_residuals"], status=rep["status"]))
                    _write(path, report)
    except BaseException:
        for c in running:
            c.stop()
            report["cases"][c.name] = c.result("cancelled")
        report["status"] = "cancelled"
        report["wall_s"] = round(time.perf_counter() - t0, 2)
        _write(path, report)
        raise
    failed = sorted(n for n, r in report["cases"].items() if r["status"] != "ok")
    report["status"] = "ok" if not failed else "failed"
    report["failed"] = failed
    report["wall_s"] = round(time.perf_counter() - t0, 2)
    _write(path, report)
    return report


def _write(path: str, report: dict) -> None:
    with atomic_open(path, "w") as fh:
        json.dump(report, fh, indent=1)
