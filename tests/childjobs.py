"""Jobs for tests/test_child.py and tests/test_cli_signals.py, run in a child process, and the parents that
start them (``python tests/childjobs.py parent|cli ...``), which those tests kill."""
import os
import re
import sys
import time

from cityseam.core.child import report_progress


def double(arrays, params):
    report_progress(0.5, "doubling")
    return {"y": arrays["x"] * params["factor"], "info": {"n": int(len(arrays["x"]))}}


def crash(arrays, params):
    print("about to crash", flush=True)
    os.abort()


def _import_like(kind):
    """Import what the real job of ``kind`` imports first: "netgen" (volume.netgen_job), "gmsh"
    (volume.gmsh_job) or "step" (export.mesh.step: FreeCAD's Part)."""
    if kind == "netgen":
        import netgen.meshing  # noqa: F401
    elif kind == "gmsh":
        import gmsh  # noqa: F401
    elif kind == "step":
        from cityseam.core.occ import part
        part()
    elif kind != "none":
        raise ValueError(kind)


def sleeper(arrays, params):
    """Import like a real job, report "CHILD <pid> <cwd>", then sleep for ``params["seconds"]``."""
    _import_like(params.get("kind", "none"))
    report_progress(0.0, f"CHILD {os.getpid()} {os.getcwd()}")
    time.sleep(float(params.get("seconds", 600)))
    return {"info": {"slept": True}}


def gil_holder(arrays, params):
    """Report "CHILD <pid> <cwd>", then hold the GIL in C for minutes (a backtracking regex), like a mesher
    whose binding does not release it: only PR_SET_PDEATHSIG can end this process from outside."""
    report_progress(0.0, f"CHILD {os.getpid()} {os.getcwd()}")
    re.match(r"(a|aa)+$", "a" * 60 + "b")
    return {"info": {}}


def _print_child(message, fraction):
    if message.startswith("CHILD "):
        print(message, flush=True)


def parent(target, kind):
    """A library user: run ``target`` in a child with no signal handling of its own, print the child's line."""
    from cityseam.core.child import run_in_child

    print(f"PARENT {os.getpid()}", flush=True)
    run_in_child(target, {}, {"kind": kind}, progress=_print_child)


def cli(config, out):
    """``cityseam run CONFIG --out OUT`` whose stages are stand-ins, and whose volume mesh stage is a
    sleeping child job in the pipeline's own temporary folder: the real CLI, pipeline.run and report."""
    from types import SimpleNamespace

    from cityseam import cli as cli_mod
    from cityseam import pipeline
    from cityseam.core.child import run_in_child

    def volume_mesh(cfg, closed, workdir=None, progress=None, cancel=None):
        run_in_child("childjobs:sleeper", {}, {}, progress=_print_child, cancel=cancel, workdir=workdir)

    pipeline.stage_footprints = lambda *a, **k: None
    pipeline.stage_buildings = lambda *a, **k: ([], {})
    pipeline.stage_domain = lambda *a, **k: SimpleNamespace(report=lambda: {})
    pipeline.stage_surface = lambda *a, **k: (None, None, {})
    pipeline.stage_close = lambda *a, **k: None
    pipeline.stage_export = lambda *a, **k: []
    pipeline.stage_volume_mesh = volume_mesh
    print(f"PARENT {os.getpid()}", flush=True)
    return cli_mod.main(["run", config, "--out", out, "--quiet"])


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    if sys.argv[1] == "parent":
        parent(*sys.argv[2:])
    elif sys.argv[1] == "cli":
        raise SystemExit(cli(*sys.argv[2:]))
