"""OKC volume meshes side by side: Gmsh tetrahedra, their polyDualMesh polyhedra, snappyHexMesh on 1 and 2 ranks.

    .venv/bin/python bench/bench_meshes.py [--sizes 4] [--variants tet,poly,snappy1,snappy2] [--iterations 20]
                                            [--json bench/results/meshes.json]

Each (building size, variant) runs in its own process (so that its peak memory is its own): ``cityseam run``'s
pipeline on the OKC sample with ``[mesh] building_size`` = near_edge = the size, then checkMesh and
``--iterations`` serial simpleFoam iterations of the written case (DIR/openfoam). Prints one row per run:
cells, hex fraction, checkMesh's max non-orthogonality and skewness and failed checks, the meshing wall time
(the volume_mesh stage, polyDualMesh included), the largest process's peak memory while meshing, simpleFoam's
seconds per iteration and peak memory; then the figures per million cells extrapolated to a 100 M-cell mesh.
Figures belong in bench/README.md, with the machine's load average at the time.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "lib"))

OKC = os.path.join(ROOT, "samples", "okc")
VARIANTS = {"tet": {"engine": "gmsh"}, "poly": {"engine": "gmsh", "cells": "poly"},
            "snappy1": {"engine": "snappy", "processors": 1}, "snappy2": {"engine": "snappy", "processors": 2}}
TARGET_CELLS = 100e6
RANK_MEMORY_GB = 4.0  # memory per core of a typical cluster node
CELLS_PER_RANK = 100e3  # cells per rank where OpenFOAM's parallel efficiency usually stays high
SOLVER_BASE_MB = 100.0  # simpleFoam's peak memory on a 5,596-tet case (the two-box test domain): its fixed part


def _cfg(size: float, variant: str, iterations: int):
    from cityseam import config as config_mod

    raw = {"project": {"name": "okc"},
           "footprints": {"path": "OKCSmallDomainJU2003.shp", "height_field": "AVGHT_M"},
           "terrain": {"dem": "okc_terrain.asc", "near_edge": size, "max_edge": 120.0},
           "mesh": {"building_size": size, "terrain_size": 30.0, "max_size": 200.0, "optimize_steps": 1,
                    "formats": ["openfoam"], **VARIANTS[variant]},
           "case": {"iterations": iterations},
           "output": {"formats": ["stl"], "surface_formats": ["stl"]}}
    return config_mod.from_dict(raw, source=f"bench-meshes-{variant}", base_dir=OKC)


def _peak_children_mb() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def one(size: float, variant: str, iterations: int) -> dict:
    """Run one variant at one size (in this process) and return its row."""
    from cityseam import pipeline
    from cityseam.export.openfoam_case import foam_run
    from cityseam.volume.snappy import parse_checkmesh

    row = {"size_m": size, "variant": variant, "load_average": list(os.getloadavg())}
    with tempfile.TemporaryDirectory(prefix="bench-meshes-") as tmp:
        out = os.path.join(tmp, "out")
        t0 = time.perf_counter()
        res = pipeline.run(_cfg(size, variant, iterations), out)
        row["run_s"] = round(time.perf_counter() - t0, 1)
        t = res.report["timings_s"]
        row["mesh_s"] = round(t["volume_mesh"], 1)
        row["mesh_peak_mb"] = round(max(_peak_children_mb(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                                        / 1024.0))
        m = res.report["mesh"]
        row["tetrahedra"] = m.get("tetrahedra")
        if "poly" in m:
            row["polydual_s"] = m["poly"].get("seconds")
        case = os.path.join(out, "openfoam")
        r = foam_run("checkMesh > log.checkMesh.bench 2>&1", case, timeout=7200)
        with open(os.path.join(case, "log.checkMesh.bench"), encoding="utf-8", errors="replace") as fh:
            check = parse_checkmesh(fh.read())
        cells = check["cells"] or 0
        types = check["cell_types"]
        row.update(cells=cells, hex_fraction=round(types.get("hexahedra", 0) / cells, 3) if cells else None,
                   cell_types=types, checkmesh_ok=check["ok"] and r.returncode == 0,
                   failed_checks=check["failed_checks"], max_non_orthogonality_deg=check["max_non_orthogonality_deg"],
                   max_skewness=check["max_skewness"])
        t0 = time.perf_counter()
        r = foam_run("/usr/bin/time -f 'peak_kb %M' simpleFoam > log.simpleFoam 2> log.time", case, timeout=7200)
        row["solve_s"] = round(time.perf_counter() - t0, 1)
        with open(os.path.join(case, "log.simpleFoam"), encoding="utf-8", errors="replace") as fh:
            log = fh.read()
        with open(os.path.join(case, "log.time"), encoding="utf-8", errors="replace") as fh:
            peak = re.search(r"peak_kb (\d+)", fh.read())
        ex = [float(v) for v in re.findall(r"ExecutionTime = ([0-9.eE+-]+) s", log)]
        row["solver_ok"] = r.returncode == 0 and "FOAM FATAL" not in log
        row["s_per_iteration"] = round((ex[-1] - ex[0]) / (len(ex) - 1), 3) if len(ex) > 1 else None
        row["solver_peak_mb"] = round(int(peak.group(1)) / 1024.0) if peak else None
        res_p = re.findall(r"Solving for p, Initial residual = ([0-9.eE+-]+)", log)
        row["p_residual_last"] = float(res_p[-1]) if res_p else None
    return row


def extrapolate(row: dict) -> dict:
    """Per million cells, and for a TARGET_CELLS mesh: solver memory, ranks and seconds per iteration."""
    mc = row["cells"] / 1e6
    out = {"mesh_s_per_mcell": row["mesh_s"] / mc}
    if row.get("solver_peak_mb"):
        out["solver_mb_per_mcell"] = max(row["solver_peak_mb"] - SOLVER_BASE_MB, 0.0) / mc
        mem_gb = out["solver_mb_per_mcell"] * TARGET_CELLS / 1e6 / 1024.0
        out["target_memory_gb"] = mem_gb
        out["ranks_for_memory"] = math.ceil(mem_gb / RANK_MEMORY_GB)
    if row.get("s_per_iteration"):
        out["s_per_iteration_per_mcell"] = row["s_per_iteration"] / mc
        ranks = math.ceil(TARGET_CELLS / CELLS_PER_RANK)
        out["ranks_for_efficiency"] = ranks
        out["target_s_per_iteration_on_those_ranks"] = out["s_per_iteration_per_mcell"] * TARGET_CELLS / 1e6 / ranks
        out["target_mesh_hours_serial"] = out["mesh_s_per_mcell"] * TARGET_CELLS / 1e6 / 3600.0
    return out


def _print(row: dict) -> None:
    ex = row.get("extrapolated", {})
    print(f"{row['size_m']:>4g} m {row['variant']:<8} cells {row['cells']:>9,} hex {row['hex_fraction'] or 0:5.2f} "
          f"nonOrtho {row['max_non_orthogonality_deg']:6.1f} skew {row['max_skewness']:6.2f} "
          f"checkMesh {'OK' if row['checkmesh_ok'] else 'FAIL ' + '; '.join(row['failed_checks'])[:60]} | "
          f"mesh {row['mesh_s']:7.1f} s peak {row['mesh_peak_mb']:6.0f} MB | "
          f"{row['s_per_iteration'] or float('nan'):6.3f} s/it peak {row['solver_peak_mb'] or 0:5.0f} MB | "
          f"100M: {ex.get('target_memory_gb', float('nan')):6.0f} GB, {ex.get('ranks_for_memory', 0)} ranks (memory), "
          f"{ex.get('target_mesh_hours_serial', float('nan')):.1f} h serial meshing", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4", help="building sizes (m), comma-separated, e.g. 4,2")
    ap.add_argument("--variants", default="tet,poly,snappy1,snappy2")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--json", default="")
    ap.add_argument("--table", nargs="+", metavar="JSON", help="print the rows saved by --json runs and stop")
    ap.add_argument("--one", nargs=2, metavar=("SIZE", "VARIANT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(float(args.one[0]), args.one[1], args.iterations)))
        return
    if args.table:
        for path in args.table:
            with open(path) as fh:
                for row in json.load(fh):
                    row["extrapolated"] = extrapolate(row)
                    _print(row)
        return
    rows = []
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)
    for size in (float(s) for s in args.sizes.split(",")):
        for variant in args.variants.split(","):
            r = subprocess.run([sys.executable, __file__, "--one", str(size), variant, "--iterations",
                                str(args.iterations)], capture_output=True, text=True)
            if r.returncode != 0:
                print(f"{size:g} m {variant}: failed: {r.stderr[-1500:]}", flush=True)
                continue
            row = json.loads(r.stdout.strip().splitlines()[-1])
            row["extrapolated"] = extrapolate(row)
            rows.append(row)
            _print(row)
            if args.json:
                with open(args.json, "w") as fh:
                    json.dump(rows, fh, indent=1)
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}", flush=True)


if __name__ == "__main__":
    main()
