"""Output writers benchmark: every surface, building and report writer on one site, per million triangles.

The site (default Boston on flat ground, bench_surface.py's settings: footprints, the walk union,
the surface stage once, timed) is built, then each writer runs once into a fresh temporary folder
that is deleted afterwards (Boston's ASCII STL is about 4 GB):
  surface:   stl (ASCII), stl_binary, obj (one group per patch), vtu, step (only with --step: OCC in a child)
  buildings: stl (ASCII), stl_binary, obj, step (FreeCAD in this process; only with --step)
  report:    the two Qt histograms (PNG), the rendered picture (PNG), report.html (which draws both again)
Per writer: wall and CPU seconds, seconds per million triangles (the surface's for the surface and
report writers, the buildings' own triangles for the building writers), MB written, MB/s, and the
peak resident memory while it ran above the memory before it (MiB; the kernel's peak counter is
reset through /proc/self/clear_refs). The surface stage's own time is printed for comparison: no
writer should be slower.

Usage:
  .venv/bin/python bench/bench_writers.py [--site boston|okc|capetown] [--only obj,stl_binary,...]
                                          [--step] [--cache FILE.pkl] [--lib DIR]
--cache: keep the built site in FILE.pkl (pickle) and reuse it on the next run (A/B runs of writers).
--lib: import the library from DIR instead (an older commit's lib/, from `git archive`, for A/B runs).
Each writer runs in a forked child of the process holding the site, so that each starts from the
same heap and its peak memory is its own.
"""
from __future__ import annotations

import argparse
import os
import pickle
import resource
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
# --lib DIR: another checkout's lib (e.g. `git archive` of a base commit) for A/B runs of the same site
_LIB = sys.argv[sys.argv.index("--lib") + 1] if "--lib" in sys.argv[:-1] else os.path.join(ROOT, "lib")
sys.path.insert(0, os.path.abspath(_LIB))


def _status_mib(key: str) -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _reset_peak() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def _cpu() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def _run_forked(func, args) -> dict:
    """Run func(*args, outdir) in a forked child (the same site in memory, a fresh heap, its own
    peak counter): {wall, cpu, mb written, peak (MiB of resident memory above the child's start)}."""
    import json

    rfd, wfd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: run, report through the pipe, leave without cleanup handlers
        code = 1
        try:
            os.close(rfd)
            d = tempfile.mkdtemp(prefix="bench-writers-")
            try:
                base = _status_mib("VmRSS")
                _reset_peak()
                c0, t0 = _cpu(), time.perf_counter()
                paths = func(*args, d)
                wall, cpu = time.perf_counter() - t0, _cpu() - c0
                peak = _status_mib("VmHWM") - base
                size = sum(os.path.getsize(p) for p in set(paths) if os.path.isfile(p)) / 1e6
            finally:
                shutil.rmtree(d, ignore_errors=True)
            os.write(wfd, json.dumps({"wall": wall, "cpu": cpu, "mb": size, "peak": peak}).encode())
            code = 0
        except BaseException:
            import traceback

            traceback.print_exc()
        finally:
            os._exit(code)
    os.close(wfd)
    with os.fdopen(rfd, "rb") as fh:
        data = fh.read()
    _, status = os.waitpid(pid, 0)
    if status != 0 or not data:
        raise RuntimeError(f"the writer's child process failed (status {status})")
    return json.loads(data)


def build_site(name: str):
    """(surface, buildings, frame, surface report, surface stage wall s) of a site."""
    import numpy as np
    from bench_surface import site_configs

    from cityseam import config, pipeline
    from cityseam.ingest.dem import load_ground
    from cityseam.surface import build_surface
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    raw, base = site_configs([])[name]
    raw = {k: dict(v) for k, v in raw.items()}
    raw["buildings"] = {"engine": "walk"}
    cfg = config.from_dict(raw, source=name, base_dir=base)
    tol = pipeline.tolerances(cfg)
    fs = pipeline.stage_footprints(cfg, tol)
    bs, _ = unite(cluster_footprints(fs.footprints, tol), "walk", tol, {"non_manifold": "separate"})
    margin = 150.0
    ext = pipeline.footprint_extent(fs)
    ext = (ext[0] - margin, ext[1] - margin, ext[2] + margin, ext[3] + margin)
    ground = load_ground(cfg["terrain"], fs.frame, ext, tol)
    box = np.array([[ext[0], ext[1]], [ext[2], ext[1]], [ext[2], ext[3]], [ext[0], ext[3]]])
    t0 = time.perf_counter()
    surface, rep = build_surface(bs, ground, box, dict(cfg["terrain"]), cfg["footprints"], tol)
    t_surface = time.perf_counter() - t0
    for b in bs:
        b.shape = None  # OCC shapes do not pickle; the walk engine makes none
    return surface, bs, fs.frame, rep, t_surface


def writers(step: bool):
    """[(group, name, func(surface, buildings, frame, rep, outdir) -> paths)]."""
    from cityseam.export import quality_report as qr
    from cityseam.export import surface as sf
    from cityseam.export.buildings import BUILDING_FORMATS, write_buildings

    out = []
    for fmt in SURFACE_NAMES:
        if fmt == "step" and not step:
            continue
        if fmt in sf.SURFACE_FORMATS:
            out.append(("surface", fmt, lambda s, b, f, r, d, fmt=fmt: sf.write_surface(s, d, formats=[fmt],
                                                                                          frame=f, name="bench")))
    for fmt in ("stl", "stl_binary", "obj", "step"):
        if fmt == "step" and not step or fmt not in BUILDING_FORMATS:
            continue
        out.append(("buildings", fmt, lambda s, b, f, r, d, fmt=fmt: write_buildings(b, d, [fmt], f, "bench")))
    # the three triangle formats in one call, as a run writes them (one triangulation per building when shared)
    out.append(("buildings", "stl+stl_binary+obj",
                lambda s, b, f, r, d: write_buildings(b, d, ["stl", "stl_binary", "obj"], f, "bench")))
    out.append(("report", "histograms", lambda s, b, f, r, d: qr.write_histograms(s, d)))
    out.append(("report", "picture", lambda s, b, f, r, d: [qr.render_surface(s, os.path.join(d, "surface.png"))]))
    out.append(("report", "report.html", lambda s, b, f, r, d: [qr.write_report_html(d, s, r, {}, title="bench")]
                + [os.path.join(d, p) for p in os.listdir(d) if p.endswith(".png")]))
    return out


SURFACE_NAMES = ("stl", "stl_binary", "obj", "vtu", "step")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", default="boston")
    ap.add_argument("--only", default="", help="writer names (group:name or name), comma separated")
    ap.add_argument("--step", action="store_true", help="also the STEP writers (OpenCASCADE; slow on a city)")
    ap.add_argument("--cache", default="", help="pickle of the built site, written once and reused")
    ap.add_argument("--lib", default="", help="the library folder to import (default: this checkout's lib)")
    args = ap.parse_args(argv)

    from cityseam.export.buildings import building_triangles

    if args.cache and os.path.exists(args.cache):
        with open(args.cache, "rb") as fh:
            surface, bs, frame, rep, t_surface = pickle.load(fh)
        print(f"site from {args.cache} (its surface stage took {t_surface:.2f} s when built)")
    else:
        surface, bs, frame, rep, t_surface = build_site(args.site)
        if args.cache:
            with open(args.cache, "wb") as fh:
                pickle.dump((surface, bs, frame, rep, t_surface), fh, protocol=pickle.HIGHEST_PROTOCOL)
    n_tri = len(surface.faces)
    n_btri = sum(len(building_triangles(b)[1]) for b in bs)
    print(f"site {args.site}: {n_tri:,} surface triangles, {len(surface.vertices):,} vertices, "
          f"{len(surface.patch_names):,} patches; {len(bs):,} buildings, {n_btri:,} building triangles; "
          f"surface stage {t_surface:.2f} s")
    only = {w for w in args.only.split(",") if w}
    rows = []
    for group, name, func in writers(args.step):
        if only and name not in only and f"{group}:{name}" not in only:
            continue
        r = _run_forked(func, (surface, bs, frame, rep))
        tri = n_btri if group == "buildings" else n_tri
        wall, cpu, size, peak = r["wall"], r["cpu"], r["mb"], r["peak"]
        rows.append((group, name, wall, cpu, wall / max(tri, 1) * 1e6, size, size / max(wall, 1e-9), peak))
        print(f"  {group}:{name}: {wall:.2f} s wall, {cpu:.2f} s CPU, {size:.1f} MB, +{peak:.0f} MiB peak",
              flush=True)
    print(f"\nsite {args.site}: {n_tri:,} surface triangles, {n_btri:,} building triangles, surface stage "
          f"{t_surface:.2f} s; load average {', '.join(f'{x:.1f}' for x in os.getloadavg())}\n")
    print("| writer | format | wall s | CPU s | s per M triangles | MB | MB/s | peak MiB above start |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for group, name, wall, cpu, per_m, size, rate, peak in rows:
        print(f"| {group} | {name} | {wall:.2f} | {cpu:.2f} | {per_m:.2f} | {size:.1f} | {rate:.1f} | {peak:.0f} |")
    slow = [f"{g}:{n}" for g, n, wall, *_ in rows if wall > t_surface]
    print(f"\nslower than the surface stage ({t_surface:.2f} s): {', '.join(slow) if slow else 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
