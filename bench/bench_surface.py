"""Seamless surface benchmark: OKC and Cape Town on their DEMs, Boston on flat ground for scale.

Usage:
  .venv/bin/python bench/bench_surface.py [--sites okc,capetown,boston] [--engine occ|walk]
                                          [--boston-clip XMIN,YMIN,XMAX,YMAX] [--optsteps N]

Per stage: wall time (s), CPU time of this process and of its children (s; on a shared machine
the CPU times are the stable numbers), and this process's peak resident memory during the stage (MiB; the
kernel's peak-RSS counter is reset before each stage through /proc/self/clear_refs), plus the
largest child process (the Netgen jobs run in children) seen so far.
Stages: footprints (read + validate), buildings (cluster + union), ground (DEM read, fill, clip),
surface (cityseam.surface.build_surface: placement, curve discretisation, 2D meshing of the terrain
and every building face, assembly, checks), write (STL + OBJ + VTU + report.html; --no-write skips it).
Targets (issue 4): surface of OKC < 1 s, Cape Town < 5 s, Boston < 30 s. The surface stage runs
--repeat times per site (default OKC 5, Cape Town 3, Boston 3) and its best run counts, as in
bench_walk.py: on this shared 2-core machine the same run varies by up to 1.5x; every run's time is
printed. The peer numbers from the issue (City4CFD, same machine class): OKC 0.7 s with a 10 m
terrain grid; ~9,900 buildings 41 s.

Triangulator choice (recorded here and in cityseam.surface.build), measured with --triangulator: the default
"cdt" (cityseam.mesh2d.tri2d: a constrained Delaunay triangulation per domain from the CDT library, MPL-2.0,
then Delaunay refinement and ODT smoothing; compiled in cityseam.native since session 5, which meshes
OKC's 217k triangles in ~0.3 s on 2 cores, against ~2.5 s for the numpy rounds it replaces) against
"netgen" (Netgen's 2D mesher, LGPL, ~8k triangles per CPU second plus ~2 ms per face, in child
processes). On OKC at near_edge 2 the CDT gives mean Qt 0.93 (Netgen 0.93). Gmsh's geo API costs
~16 us per boundary point and its synchronise step was ~2.6 s for 20k curves, more than the whole
CDT mesh. Shewchuk's Triangle (`triangle` package) was not used: it may
not be used commercially without its author's permission.
"""
from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))

BOSTON_CANDIDATES = [os.path.join(ROOT, "tests", "data", "boston", "boston_buildings_utm19n.gpkg"),
                     "/work/shared/data/boston/boston_buildings_utm19n.gpkg"]


def _reset_peak() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def _peak_mib() -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _children_mib() -> float:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def _cpu() -> tuple[float, float]:
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, ch.ru_utime + ch.ru_stime


def measure(rows, site, stage, func, *args, **kw):
    """Run one stage: wall s, CPU s of this process and of its (Netgen) children, peak memory."""
    _reset_peak()
    c0 = _cpu()
    t0 = time.perf_counter()
    out = func(*args, **kw)
    c1 = _cpu()
    rows.append((site, stage, time.perf_counter() - t0, c1[0] - c0[0], c1[1] - c0[1], _peak_mib(), _children_mib()))
    return out


def site_configs(boston_clip):
    okc = os.path.join(ROOT, "samples", "okc")
    cpt = os.path.join(ROOT, "samples", "capetown")
    boston = next((p for p in BOSTON_CANDIDATES if os.path.exists(p)), None)
    out = {
        "okc": ({"footprints": {"path": "OKCSmallDomainJU2003.shp", "height_field": "AVGHT_M"},
                 "terrain": {"dem": "okc_terrain.asc"}}, okc),
        "capetown": ({"footprints": {"path": "saltriver_buildings_utm34s.gpkg", "layer": "buildings",
                                     "height_field": "building_height", "id_field": "osm_id",
                                     "ground_field": "ground_height", "top_absolute_field": "roof_height",
                                     "base_absolute_field": "bottom_roof_height"},
                      "terrain": {"dem": "dem_3318CDclip_utm34s_25m.tif"}}, cpt),
    }
    if boston:
        fp = {"path": boston, "layer": "buildings", "floors_field": "stories", "floor_height": 3.5,
              "default_height": 3.5}
        if boston_clip:
            fp["clip"] = boston_clip
        out["boston"] = ({"footprints": fp, "terrain": {"flat_elevation": 0.0}}, os.path.dirname(boston))
    return out


def run_site(name, raw, base, engine, margin, rows, optsteps, triangulator=None, write_files=True, repeat=1):
    from cityseam import config, pipeline
    from cityseam.surface import build_surface
    from cityseam.export.quality_report import write_report_html
    from cityseam.export.surface import write_surface
    from cityseam.ingest.dem import load_ground
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    raw = dict(raw)
    raw["buildings"] = {"engine": engine}
    cfg = config.from_dict(raw, source=name, base_dir=base)
    tol = pipeline.tolerances(cfg)
    fs = measure(rows, name, "footprints", pipeline.stage_footprints, cfg, tol)
    bs, urep = measure(rows, name, "buildings", lambda: unite(cluster_footprints(fs.footprints, tol), engine, tol,
                                                             {"non_manifold": "separate"}))
    ext = pipeline.footprint_extent(fs)
    ext = (ext[0] - margin, ext[1] - margin, ext[2] + margin, ext[3] + margin)
    ground = measure(rows, name, "ground", load_ground, cfg["terrain"], fs.frame, ext, tol)
    box = np.array([[ext[0], ext[1]], [ext[2], ext[1]], [ext[2], ext[3]], [ext[0], ext[3]]])
    tcfg = dict(cfg["terrain"])
    if optsteps is not None:
        tcfg["netgen_optsteps"] = optsteps
    if triangulator:
        tcfg["triangulator"] = triangulator
    # the surface stage `repeat` times (the same input, the same output): the best run's row is kept,
    # every run's wall time goes into the report (this machine's speed drifts by up to 1.5x)
    walls, best = [], None
    for _ in range(max(1, repeat)):
        trial = []
        surface = None  # the previous run's surface is not part of this run's peak memory
        surface, rep = measure(trial, name, "surface", build_surface, bs, ground, box, tcfg,
                               cfg["footprints"], tol)
        walls.append(trial[0][2])
        if best is None or trial[0][2] < best[0][2]:
            best, best_rep = trial, rep
    rows += best
    rep = dict(best_rep, surface_runs=walls)
    out = tempfile.mkdtemp(prefix=f"bench-surface-{name}-") if write_files else "(not written)"

    def write():
        write_surface(surface, out)
        write_report_html(out, surface, rep, fs.summary(), title=f"{name} surface")

    if write_files:
        measure(rows, name, "write", write)
    rep = dict(rep, union={"clusters": urep["clusters"], "failed_clusters": len(urep["failed_clusters"]),
                           "fallbacks": len(urep.get("fallbacks") or [])})
    return len(fs.footprints), len(bs), rep, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sites", default="okc,capetown,boston")
    ap.add_argument("--engine", default="walk")
    ap.add_argument("--margin", type=float, default=150.0, help="terrain beyond the buildings (m)")
    ap.add_argument("--boston-clip", default="", help="XMIN,YMIN,XMAX,YMAX in EPSG:32619 (default: all)")
    ap.add_argument("--near-edge", type=float, default=None, help="[terrain] near_edge (m; default 2)")
    ap.add_argument("--triangulator", default=None, help="[terrain] triangulator: cdt (default) | netgen")
    ap.add_argument("--no-write", action="store_true", help="skip the write stage (Boston: 26M triangles, "
                    "5 GB of ASCII STL)")
    ap.add_argument("--repeat", default="okc:5,capetown:3,boston:3",
                    help="surface runs per site, the best counts (site:N,...; or one N for all)")
    ap.add_argument("--optsteps", type=int, default=None, help="Netgen 2D optimisation steps (default 3; "
                    "1 measured on OKC: +17 %% triangles, mean Qt 0.923 instead of 0.932, 8 %% less Netgen CPU)")
    args = ap.parse_args(argv)
    clip = [float(v) for v in args.boston_clip.split(",")] if args.boston_clip else []
    configs = site_configs(clip)
    if ":" in args.repeat:
        repeats = {k: int(v) for k, v in (item.split(":") for item in args.repeat.split(","))}
    else:
        repeats = {k: int(args.repeat) for k in configs}
    rows, summary = [], []
    for name in args.sites.split(","):
        if name not in configs:
            print(f"{name}: no data here, skipped")
            continue
        raw, base = configs[name]
        raw = {k: dict(v) for k, v in raw.items()}
        if args.near_edge is not None:
            raw["terrain"]["near_edge"] = args.near_edge
        n_fp, n_b, rep, out = run_site(name, raw, base, args.engine, args.margin, rows, args.optsteps,
                                       args.triangulator, write_files=not args.no_write,
                                       repeat=repeats.get(name, 1))
        summary.append((name, n_fp, n_b, rep, out))
    print(f"{'site':10s} {'stage':11s} {'wall s':>8s} {'cpu s':>7s} {'child cpu':>9s} {'peak MiB':>9s} {'child MiB':>9s}")
    for site, stage, t, cpu, ccpu, mem, child in rows:
        print(f"{site:10s} {stage:11s} {t:8.2f} {cpu:7.2f} {ccpu:9.2f} {mem:9.0f} {child:9.0f}")
    print()
    target = {"okc": 1.0, "capetown": 5.0, "boston": 30.0}
    print(f"{'site':10s} {'fp':>6s} {'bldg':>6s} {'triangles':>10s} {'loops':>5s} {'nonm':>4s} {'inc':>4s} "
          f"{'selfX':>5s} {'degen':>5s} "
          f"{'Qt mean':>7s} {'bldg Qt':>7s} {'Qt min':>7s} {'<0.1':>5s} {'surface s':>9s} {'target':>6s}  stitch timings")
    for name, n_fp, n_b, rep, out in summary:
        qt = rep["qt"]
        ts = [r for r in rows if r[0] == name and r[1] == "surface"][0][2]
        print(f"{name:10s} {n_fp:6d} {n_b:6d} {rep['triangles']:10d} {rep['boundary_loops']:5d} "
              f"{rep['non_manifold_edges']:4d} {rep['inconsistent_edges']:4d} "
              f"{rep['self_intersections']:5d} {rep['degenerate']:5d} {qt['mean']:7.3f} {qt['buildings']['mean']:7.3f} "
              f"{qt['min']:7.3f} {qt['below_0_1']:5d} {ts:9.2f} {target.get(name, 0):6.1f}  {rep['timings']}")
        print(f"           terrain Qt {qt['terrain']['mean']:.3f} / min {qt['terrain']['min']:.3f}; walls "
              f"{qt['walls']['mean']:.3f} / {qt['walls']['min']:.3f}; roofs {qt['roofs']['mean']:.3f} / "
              f"{qt['roofs']['min']:.3f}; triangulator {rep['triangulator']}")
        runs = rep["surface_runs"]
        print(f"           surface runs (s): {', '.join(f'{w:.2f}' for w in runs)}: best {min(runs):.2f}, median "
              f"{float(np.median(runs)):.2f} of {len(runs)}")
        print(f"           union: {rep['union']}; left out of the surface: {len(rep['excluded'])}")
        for e in rep["excluded"][:10]:
            print(f"             left out: {e['building']}: {e['reason']}")
        if rep.get("broken_edges"):
            print(f"           broken edges at: {rep['broken_edges'][:10]}")
        if rep.get("poor_triangles"):
            print(f"           Qt < 0.1 at: {rep['poor_triangles'][:5]}")
        if rep.get("hairline_gaps"):
            print(f"           {len(rep['hairline_gaps'])} hairline gap(s) between buildings; excluded: "
                  f"{len(rep.get('excluded', []))}; outputs in {out}")
    print(f"\nload average: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
