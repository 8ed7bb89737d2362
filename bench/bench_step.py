"""STEP export benchmark on OKC: fluid-domain STEP and surface.step time against the volume-mesh time.

The OKC sample (samples/okc/okc.toml: 155 JU2003 footprints, the constructed terrain, COST 732
domain, the [mesh] settings of the sample) through the pipeline stages, then:
  - the volume mesh (Netgen in its child process), timed;
  - cityseam.export.mesh.step.write_step (planar-region B-rep with shared edges, in its child), timed;
  - cityseam.export.step_brep.write_surface_step_in_child on the seamless surface, timed.
Prints one Markdown table (copied into bench/README.md by hand).

Usage: .venv/bin/python bench/bench_step.py [--config samples/okc/okc.toml]
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=os.path.join(ROOT, "samples", "okc", "okc.toml"))
    args = ap.parse_args(argv)

    from cityseam import config, pipeline
    from cityseam.export.mesh.step import write_step
    from cityseam.export.step_brep import write_surface_step_in_child

    cfg = config.load(args.config)
    tol = pipeline.tolerances(cfg)
    fs = pipeline.stage_footprints(cfg, tol)
    buildings, _ = pipeline.stage_buildings(cfg, fs, tol)
    spec = pipeline.stage_domain(cfg, buildings)
    _, surface, _ = pipeline.stage_surface(cfg, fs, buildings, spec, tol)
    closed = pipeline.stage_close(cfg, surface, spec, tol)
    t0 = time.perf_counter()
    vm = pipeline.stage_volume_mesh(cfg, closed)
    t_vol = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="bench_step_") as out:
        t0 = time.perf_counter()
        path = write_step(vm, out, fs.frame, cfg.name)[0]
        t_fluid = time.perf_counter() - t0
        text = open(path, encoding="latin-1").read()
        fluid_faces = len(re.findall(r"ADVANCED_FACE\(", text))
        fluid_mb = os.path.getsize(path) / 1e6
        spath = os.path.join(out, f"{cfg.name}_surface.step")
        t0 = time.perf_counter()
        write_surface_step_in_child(surface, spath, fs.frame, cfg.name)
        t_surf = time.perf_counter() - t0
        stext = open(spath, encoding="latin-1").read()
        surf_faces = len(re.findall(r"ADVANCED_FACE\(", stext))
        solids = stext.count("MANIFOLD_SOLID_BREP(")
        surf_mb = os.path.getsize(spath) / 1e6
    print(f"site {cfg.name}: {len(surface.faces)} surface triangles, {len(vm.bfaces)} boundary triangles, "
          f"{len(vm.tets)} tets\n")
    print("| step | time (s) | B-rep faces | file (MB) | notes |")
    print("|---|---:|---:|---:|---|")
    print(f"| volume mesh (Netgen) | {t_vol:.1f} | | | {len(vm.tets)} tets |")
    print(f"| fluid STEP | {t_fluid:.1f} | {fluid_faces} | {fluid_mb:.1f} | {len(vm.bfaces)} boundary triangles |")
    print(f"| surface.step | {t_surf:.1f} | {surf_faces} | {surf_mb:.1f} | terrain shell + {solids} building solids |")
    print(f"\nfluid STEP / volume mesh = {t_fluid / t_vol:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
