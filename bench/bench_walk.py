"""The walk against its peers: OCC multiFuse, manifold3d batch union, shapely unary_union (2D).

Usage:
  .venv/bin/python bench/bench_walk.py [--tiles 8] [--slabs 50] [--no-boston] [--occ-boston]
                                       [--skip-occ] [--sets okc,tiled,slabs,boston]

Sets: OKC (155 prisms), OKC repeated on tiles x tiles (about 9,900), slabs x slabs touching slabs
(row houses sharing every wall, one cluster, heights varying), Boston (22,188 footprints,
tests/data/boston, height = 3.5 m x max(stories, 1)).
Per set and engine: wall and CPU time (s), peak RSS (MiB, the call's own high-water mark), the
union volume (m^3), and the ratios peer / walk in wall and in CPU time (the CPU ratio is the fair
one on a shared machine). Every module is imported, and every engine called once on two boxes, before the clocks start
(peers included). The walk row is one joint walk over all prisms
(cityseam.union.walk3d.unite_prisms: disjoint groups need no clustering); "walk (runner)" is the
engine run through cityseam.union.runner.unite as the pipeline does (clustering, then batches of clusters
in joint walks, with per-cluster results, notes and fallbacks).
OCC on Boston takes minutes and many GiB: only with --occ-boston.
Timing: every engine of a set gets the same number of runs (--repeat; default 7 on sets under
1,000 parts, 3 under 15,000, 1 on Boston) and its best wall and CPU time count.
Targets (issue 3): OCC / walk >= 20 and manifold3d / walk >= 1 on every set; Boston < 5 s, < 2 GiB;
the table ends with a line per target (met / not met / peer failed).
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "lib"))
sys.path.insert(0, HERE)

from bench_union import BOSTON, BOSTON_SHARED, OKC_SHP, _peak_mib, _reset_peak, ingest, tile  # noqa: E402

from cityseam.core.model import Footprint  # noqa: E402
from cityseam.core.tolerances import Tolerances  # noqa: E402


REPEAT = 1  # runs per engine and set; the best wall and CPU time count (set per data set in main)


def measure(func, *args):
    """(result, (wall s, CPU s of this process), peak RSS MiB during the calls): the best of REPEAT runs."""
    import time

    _reset_peak()
    best = (float("inf"), float("inf"))
    for _ in range(REPEAT):
        t0, c0 = time.perf_counter(), time.process_time()
        out = func(*args)
        best = (min(best[0], time.perf_counter() - t0), min(best[1], time.process_time() - c0))
    return out, best, _peak_mib()


MEM_LIMIT_GIB = 8.0


def _child(conn, func, args):
    import resource

    lim = int(MEM_LIMIT_GIB * 2 ** 30)
    resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    try:
        conn.send(("ok", measure(func, *args)))
    except MemoryError:
        conn.send(("failed", f"out of memory (> {MEM_LIMIT_GIB:g} GiB address space)"))
    except Exception as exc:  # report, do not lose the table
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))


def guarded(func, *args):
    """measure() in a forked child with an address-space limit; (result, times, MiB) or a reason string."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    a, b = ctx.Pipe()
    p = ctx.Process(target=_child, args=(b, func, args))
    p.start()
    p.join()
    if a.poll():
        status, val = a.recv()
        return val if status == "ok" else val
    return f"child died (exit code {p.exitcode}, likely out of memory)"


def slabs(n: int) -> list[Footprint]:
    """n x n slabs 8 m x 6 m sharing every wall, heights 6..15 m in a fixed pattern."""
    out = []
    for i in range(n):
        for j in range(n):
            x, y = 8.0 * i, 6.0 * j
            shell = np.array([[x, y], [x + 8, y], [x + 8, y + 6], [x, y + 6]])
            out.append(Footprint(f"s{i}_{j}", f"s{i}_{j}", shell, [], 0.0, 6.0 + 3.0 * ((i * 7 + j * 3) % 4)))
    return out


def run_walk(fps, tol):
    from cityseam.union.walk3d import grid_prisms, unite_prisms

    res = unite_prisms(grid_prisms(fps, tol), tol)
    return res.volume, len(res.polyhedra)


def run_walk_runner(fps, tol):
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    clusters = cluster_footprints(fps, tol)
    buildings, rep = unite(clusters, "walk", tol, {})
    return rep["volume_m3"], len(buildings), len(rep["failed_clusters"])


def run_occ(fps, tol):
    from cityseam.union.solids import prism_solid

    solids = [prism_solid(f) for f in fps]
    fused = solids[0].multiFuse(solids[1:], tol.fuzzy) if len(solids) > 1 else solids[0]
    return fused.Volume, len(fused.Solids)


def run_manifold(fps, tol):
    import manifold3d as m3

    ms = []
    for f in fps:
        cs = m3.CrossSection([np.asarray(f.shell, float), *[np.asarray(h, float) for h in f.holes]],
                             m3.FillRule.Positive)
        ms.append(cs.extrude(f.top - f.base).translate((0.0, 0.0, f.base)))
    u = m3.Manifold.batch_boolean(ms, m3.OpType.Add)
    return u.volume(), u.decompose().__len__() if hasattr(u, "decompose") else None


def run_walk2d(fps, tol):
    from cityseam.union.walk2d import union_polygons

    u = union_polygons([(f.shell, f.holes) for f in fps], tol)
    return u.area, len(u.polygons)


def run_shapely(fps, tol):
    import shapely
    from shapely.geometry import Polygon

    g = shapely.unary_union([Polygon(f.shell, f.holes) for f in fps])
    return g.area, len(getattr(g, "geoms", [g]))


def _warm_imports():
    """Import what the timed calls use, so that no row pays for an import."""
    import manifold3d  # noqa: F401
    import shapely  # noqa: F401
    from shapely.geometry import Polygon  # noqa: F401

    from cityseam.union.solids import prism_solid  # noqa: F401  (FreeCAD's Part)
    from cityseam.union import walk2d, walk3d  # noqa: F401
    from cityseam.union.cluster import cluster_footprints  # noqa: F401
    from cityseam.union.runner import unite  # noqa: F401


def _warm_up(tol):
    """One tiny call of every engine before the clocks start (first-call set-up is not union work).

    Forked peer children inherit the warmed parent."""
    two = [Footprint("w0", "w0", np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]), [], 0.0, 6.0),
           Footprint("w1", "w1", np.array([[2.0, 1.0], [7.0, 1.0], [7.0, 5.0], [2.0, 5.0]]), [], 0.0, 9.0)]
    for run in (run_walk, run_occ, run_manifold, run_walk2d, run_shapely):
        run(two, tol)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiles", type=int, default=8)
    ap.add_argument("--slabs", type=int, default=50)
    ap.add_argument("--sets", default="okc,tiled,slabs,boston")
    ap.add_argument("--no-boston", action="store_true")
    ap.add_argument("--occ-boston", action="store_true")
    ap.add_argument("--skip-occ", action="store_true")
    ap.add_argument("--skip-manifold", action="store_true")
    ap.add_argument("--runner", action="store_true", help="also time the per-cluster runner")
    ap.add_argument("--repeat", type=int, default=0, help="runs per engine, best counts (default: 7 on sets "
                    "under 1,000 parts, where one run of the walk is ~15 ms and noise-bound; 3 under 15,000, "
                    "where the first run pays for fresh memory (OKC 8x8: 1.0 s, then 0.69 s); else 1)")
    args = ap.parse_args(argv)
    tol = Tolerances()
    _warm_imports()
    _warm_up(tol)
    sets = args.sets.split(",")
    data = []
    okc, _ = ingest("okc", OKC_SHP, tol)
    if "okc" in sets:
        data.append(("OKC", okc))
    if "tiled" in sets:
        data.append((f"OKC {args.tiles}x{args.tiles}", tile(okc, args.tiles)))
    if "slabs" in sets:
        data.append((f"{args.slabs * args.slabs} touching slabs", slabs(args.slabs)))
    if "boston" in sets and not args.no_boston:
        path = BOSTON if os.path.exists(BOSTON) else BOSTON_SHARED
        from bench_union import ingest_plain_ogr
        data.append(("Boston", ingest_plain_ogr(path, tol, "stories", 3.5)))
    rows = []
    header = (f"{'set':<22} {'parts':>6}  {'engine':<40} {'wall s':>9} {'CPU s':>9} {'peak MiB':>9} "
              f"{'volume m3 / area m2':>22} {'peer/walk':>9} {'CPU ratio':>9}")
    print(header, flush=True)
    ref_t = {}

    def show(row):
        label, n, eng, t, m, v, r = row
        base = ref_t.get((label, "2D" in eng))
        rc = t[1] / base[1] if base and base[1] > 0 and r != 1.0 else 1.0
        print(f"{label:<22} {n:>6}  {eng:<40} {t[0]:>9.3f} {t[1]:>9.3f} {m:>9.0f} {v:>22.3f} {r:>9.2f} {rc:>9.2f}",
              flush=True)

    global REPEAT
    for label, fps in data:
        REPEAT = args.repeat or (7 if len(fps) < 1000 else 3 if len(fps) < 15000 else 1)  # same for every engine
        (wv, wn), tw, mw = measure(run_walk, fps, tol)
        ref_t[(label, False)] = tw
        rows.append((label, len(fps), "walk (3D, one joint walk)", tw, mw, wv, 1.0))
        show(rows[-1])
        if args.runner:
            (rv, rn, rf), tr, mr = measure(run_walk_runner, fps, tol)
            rows.append((label, len(fps), f"walk (pipeline runner, {rf} failed)", tr, mr, rv, tr[0] / tw[0]))
            show(rows[-1])
        if not args.skip_occ and (label != "Boston" or args.occ_boston):
            r = guarded(run_occ, fps, tol)
            if isinstance(r, str):
                print(f"{label:<22} {len(fps):>6}  OCC multiFuse: {r}", flush=True)
                r = ((float("nan"), 0), (float("nan"), float("nan")), float("nan"))
            (ov, on), to, mo = r
            rows.append((label, len(fps), "OCC multiFuse", to, mo, ov, to[0] / tw[0]))
            show(rows[-1])
        r = guarded(run_manifold, fps, tol) if not args.skip_manifold else "skipped (--skip-manifold)"
        if isinstance(r, str):
            print(f"{label:<22} {len(fps):>6}  manifold3d: {r}", flush=True)
            r = ((float("nan"), 0), (float("nan"), float("nan")), float("nan"))
        (mv, mn), tm, mm = r
        rows.append((label, len(fps), "manifold3d batch union", tm, mm, mv, tm[0] / tw[0]))
        show(rows[-1])
        (a2, n2), t2, m2 = measure(run_walk2d, fps, tol)
        ref_t[(label, True)] = t2
        rows.append((label, len(fps), "walk 2D (footprint union)", t2, m2, a2, 1.0))
        show(rows[-1])
        (sa, sn), ts, ms = measure(run_shapely, fps, tol)
        rows.append((label, len(fps), "shapely unary_union (2D)", ts, ms, sa, ts[0] / t2[0]))
        show(rows[-1])
    print("\n" + header)
    for row in rows:
        show(row)
    print("peer/walk: wall time of the peer over the walk's wall time in the same set (3D rows: over the 3D walk,"
          " shapely: over the 2D walk); CPU ratio: the same in CPU time; > 1 means the walk is faster.")
    print("\ntargets (issue 3):")
    for label, _n, eng, t, m, v, r in rows:
        walk_t = ref_t.get((label, False))
        if eng == "OCC multiFuse":
            what, need = "OCC / walk >= 20", 20.0
        elif eng == "manifold3d batch union":
            what, need = "manifold3d / walk >= 1", 1.0
        else:
            continue
        if t[0] != t[0]:  # nan: the peer failed
            print(f"  {label:<22} {what:<24} peer failed (walk {walk_t[0]:.3f} s)")
            continue
        rc = t[1] / walk_t[1] if walk_t[1] > 0 else float("inf")
        state = "met" if r >= need else ("met in CPU time" if rc >= need else "NOT met")
        print(f"  {label:<22} {what:<24} wall {r:8.2f}  CPU {rc:8.2f}  {state}")
    for label, _n, eng, t, m, v, r in rows:
        if label == "Boston" and eng.startswith("walk (3D"):
            ok = t[0] < 5.0 and m < 2048
            print(f"  Boston walk < 5 s and < 2 GiB: {t[0]:.2f} s wall ({t[1]:.2f} s CPU), {m:.0f} MiB: "
                  f"{'met' if ok else ('met in CPU time' if t[1] < 5.0 and m < 2048 else 'NOT met')}")


if __name__ == "__main__":
    main()
