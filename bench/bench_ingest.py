"""Footprint ingest benchmark: read + validate wall time and peak memory for OKC, Helsinki and Boston.

    cd /work/main && .venv/bin/python bench/bench_ingest.py [--repeat N]

Each data set runs in a fresh child process (so peak RSS is its own): the best of N timed runs of
read_features and validate (wall time, and the process CPU time, which a busy machine disturbs
less), then one run under tracemalloc for the peak of Python allocations (GDAL's own C
allocations are only in the RSS column).
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import resource
import sys
import time
import tracemalloc

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "lib"))

CASES = {
    "okc": (os.path.join(ROOT, "samples", "okc", "OKCSmallDomainJU2003.shp"), {"height_field": "AVGHT_M"}),
    "helsinki": (os.path.join(ROOT, "tests", "data", "helsinki", "Helsinki.osm.pbf"),
                 {"height_field": "height", "floors_field": "building:levels", "base_field": "min_height",
                  "base_floors_field": "building:min_level", "default_height": 9.0}),
    "boston": (os.path.join(ROOT, "tests", "data", "boston", "boston_buildings_utm19n.gpkg"),
               {"floors_field": "stories", "floor_height": 3.5}),
}


def _run(name: str, repeat: int, out) -> None:
    from cityseam import config
    from cityseam.footprints.load import validate
    from cityseam.ingest.vector import read_features
    from cityseam.core.tolerances import Tolerances

    path, extra = CASES[name]
    cfg = config.defaults()["footprints"]
    cfg.update(extra)
    cfg["path"] = path
    project = {"crs": "", "precision": 0.001}
    tol = Tolerances.from_precision(0.001)
    t_read = t_val = cpu = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        rr = read_features(cfg, project, tol)
        t1 = time.perf_counter()
        fs = validate(rr, cfg, tol)
        t2 = time.perf_counter()
        t_read, t_val = min(t_read, t1 - t0), min(t_val, t2 - t1)
        cpu = min(cpu, time.process_time() - c0)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    tracemalloc.start()
    fs = validate(read_features(cfg, project, tol), cfg, tol)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    s = fs.summary()
    out.put((name, s["input"], s["used"], s["repaired"], s["rejected"], len(fs.footprints), t_read, t_val, cpu,
             peak / 2**20, rss_mb))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("cases", nargs="*", default=list(CASES))
    args = ap.parse_args()
    ctx = mp.get_context("spawn")
    rows = []
    for name in args.cases:
        q = ctx.Queue()
        p = ctx.Process(target=_run, args=(name, args.repeat, q))
        p.start()
        rows.append(q.get())
        p.join()
    head = ("data", "input", "used", "repaired", "rejected", "polygons", "read s", "validate s", "total s",
            "cpu s", "py peak MB", "RSS MB")
    print(" | ".join(f"{h:>10}" for h in head))
    print("-" * (13 * len(head)))
    for name, n, u, rp, rj, npoly, tr, tv, cpu, peak, rss in rows:
        vals = (name, n, u, rp, rj, npoly, f"{tr:.3f}", f"{tv:.3f}", f"{tr + tv:.3f}", f"{cpu:.3f}", f"{peak:.1f}",
                f"{rss:.0f}")
        print(" | ".join(f"{v:>10}" for v in vals))


if __name__ == "__main__":
    main()
