"""Wind-study timings on OKC: one round mesh for 12 directions vs 12 rotated rectangles; solver s/iteration.

    .venv/bin/python bench/bench_study.py [--iterations 20] [--building-size 12]

Prints: the round run's meshing time (once for all directions), the time to mesh one rotated rectangular
domain (x 12 for a per-direction study), and simpleFoam's seconds per iteration of one case on 1 and 2
MPI ranks. Figures belong in bench/README.md, with the machine's load at the time.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "lib"))

from cityseam import config as config_mod  # noqa: E402
from cityseam import pipeline  # noqa: E402
from cityseam.export.openfoam_case import allrun, foam_run  # noqa: E402

OKC = os.path.join(ROOT, "samples", "okc")


def _cfg(shape: str, building_size: float, iterations: int, processors: int = 1):
    raw = {"project": {"name": "okc"},
           "footprints": {"path": "OKCSmallDomainJU2003.shp", "height_field": "AVGHT_M"},
           "terrain": {"dem": "okc_terrain.asc", "near_edge": 10.0, "max_edge": 120.0},
           "domain": {"shape": shape},
           "mesh": {"building_size": building_size, "terrain_size": 30.0, "max_size": 200.0, "optimize_steps": 1,
                    "formats": ["openfoam"]},
           "case": {"iterations": iterations, "processors": processors},
           "output": {"formats": ["stl"]}}
    if shape == "round":
        raw["study"] = {"sectors": 12}
    return config_mod.from_dict(raw, source="bench-study", base_dir=OKC)


def _seconds_per_iteration(case: str, processors: int) -> float:
    with open(os.path.join(case, "Allrun"), "w") as fh:
        fh.write(allrun(processors))
    if processors > 1:
        with open(os.path.join(case, "system", "decomposeParDict"), "w") as fh:
            fh.write(f"FoamFile {{ version 2.0; format ascii; class dictionary; object decomposeParDict; }}\n"
                     f"numberOfSubdomains {processors};\nmethod scotch;\n"
                     f"hierarchicalCoeffs {{ n ({processors} 1 1); delta 0.001; order xyz; }}\n")
    for d in os.listdir(case):
        if re.fullmatch(r"[1-9]\d*", d) or d.startswith("processor"):
            import shutil
            shutil.rmtree(os.path.join(case, d))
    r = foam_run("bash ./Allrun", case, timeout=7200)
    log = open(os.path.join(case, "log.simpleFoam")).read()
    if r.returncode != 0:
        raise SystemExit(f"{case}: Allrun failed:\n{r.stdout[-2000:]}\n{log[-2000:]}")
    clock = [float(v) for v in re.findall(r"ClockTime = ([0-9.]+) s", log)]
    return (clock[-1] - clock[0]) / max(len(clock) - 1, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--building-size", type=float, default=12.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-study-") as tmp:
        t0 = time.perf_counter()
        res = pipeline.run(_cfg("round", args.building_size, args.iterations), os.path.join(tmp, "round"))
        wall = time.perf_counter() - t0
        t = res.report["timings_s"]
        print(f"round domain, 12 directions: run {wall:.1f} s (volume_mesh {t['volume_mesh']:.1f} s, "
              f"study cases {t.get('study', 0):.1f} s), {res.report['mesh']['tetrahedra']} tetrahedra")
        cfg = _cfg("rectangle", args.building_size, args.iterations)
        tol = pipeline.tolerances(cfg)
        fset = pipeline.stage_footprints(cfg, tol)
        buildings, _ = pipeline.stage_buildings(cfg, fset, tol)
        t0 = time.perf_counter()
        spec = pipeline.stage_domain(cfg, buildings)
        _, surface, _ = pipeline.stage_surface(cfg, fset, buildings, spec, tol)
        closed = pipeline.stage_close(cfg, surface, spec, tol)
        vm = pipeline.stage_volume_mesh(cfg, closed)
        one = time.perf_counter() - t0
        print(f"rectangle, one direction: domain+surface+close+volume {one:.1f} s ({len(vm.tets)} tetrahedra); "
              f"x 12 directions = {12 * one:.0f} s")
        case = os.path.join(tmp, "round", "study", "dir_000")
        for n in (1, 2):
            print(f"simpleFoam on {n} rank(s): {_seconds_per_iteration(case, n):.2f} s per iteration "
                  f"({args.iterations} iterations)")


if __name__ == "__main__":
    main()
