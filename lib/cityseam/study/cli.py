"""``cityseam solve DIR [--jobs K]`` and ``cityseam comfort DIR``: the wind-study commands of :mod:`cityseam.cli`."""
from __future__ import annotations

import os
import sys

from .cases import load_study


def _print_case(name: str, iteration: int, total: int, residuals: dict) -> None:
    status = residuals.get("status")
    res = " ".join(f"{f} {residuals[f]:.2e}" for f in ("Ux", "Uy", "p", "k", "epsilon") if f in residuals)
    tail = f" {status}" if status else ""
    print(f"[{name}] iteration {iteration}/{total} {res}{tail}".rstrip(), file=sys.stderr, flush=True)


def _print_stage(message: str, fraction: float) -> None:
    print(f"[{message}] {100 * fraction:3.0f}%", file=sys.stderr, flush=True)


def run_study_command(args) -> int:
    """Run ``solve`` or ``comfort`` for the parsed arguments; returns the exit code (1 if a case failed).

    CitySeamError, KeyboardInterrupt and SIGTERM propagate to :func:`cityseam.cli.main`, which
    maps them to exit codes (a running solve stops its cases first).
    """
    from .comfort import write_comfort
    from .solve import solve_study

    outdir = os.path.abspath(args.dir)
    if args.command == "solve":
        rep = solve_study(outdir, jobs=args.jobs, progress=_print_case)
        for name, c in sorted(rep["cases"].items()):
            res = ", ".join(f"{f} {v:.2e}" for f, v in c["final_residuals"].items() if f in ("Ux", "p"))
            print(f"{name}: {c['status']}, {c['iterations']} iterations{' (converged)' if c['converged'] else ''}, "
                  f"{res}, {c['wall_s']:.1f} s")
            if c["status"] == "failed":
                print(f"  {c.get('log')}:\n" + "\n".join("    " + ln for ln in c.get("log_tail", "").splitlines()))
        print(f"report: {os.path.join(outdir, 'study', 'report.json')}")
        if rep["status"] != "ok":
            return 1
        if not load_study(outdir).get("climate"):
            return 0
    comfort = write_comfort(outdir, progress=_print_stage)
    for name in comfort["outputs"]:
        print(f"  {os.path.join(outdir, 'comfort', name)}")
    if "classes" in comfort:
        print("comfort classes: " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in comfort["classes"].items()))
    return 0
