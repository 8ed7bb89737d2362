"""The walk against its peers: OCC multiFuse, manifold3d batch union, shapely unary_union (2D).

Usage:
  .venv/bin/python bench/bench_walk.py [--tiles 8] [--slabs 50] [--no-boston] [--occ-boston]
                                       [--skip-occ] [--skip-manifold] [--runner] [--repeat N]
                                       [--sets okc,tiled,slabs,boston]

Sets: OKC (155 prisms, none touching), OKC repeated on tiles x tiles (--tiles 8: 9,920 prisms;
--tiles 4,8 gives one set per size), slabs x slabs touching slabs (row houses sharing every wall,
one cluster, heights varying), Boston (22,188 footprints, tests/data/boston, height = 3.5 m x
max(stories, 1)). Every set is in the site's local frame (metres from the floor of its bounding box's
minimum), as the pipeline hands it on; every engine gets the same Footprint list.

Engines, and what each timed call includes (the inputs are the footprints in every case, so
building each engine's own input shapes from them is timed):
  walk (3D, one joint walk)  cityseam.union.walk3d: grid_prisms (snapping the outlines onto the grid)
                             + unite_prisms with its own output checks (closed, oriented shells,
                             volumes); disjoint groups need no clustering. Result: one polyhedron
                             (polygon faces) per shell.
  walk (pipeline runner)     --runner: cluster_footprints + cityseam.union.runner.unite as the pipeline
                             calls it (batches of clusters in joint walks, notes, fallbacks).
  OCC multiFuse, one call    prism_solid per footprint (a Part.Solid) + one multiFuse of all of
                             them with fuzzy = tol.fuzzy; removeSplitter and isValid are not run
                             (the pipeline's OCC engine runs both).
  OCC multiFuse per cluster  cluster_footprints (timed) + per cluster of more than one prism the
                             same multiFuse; singletons pass through. This is what the pipeline's
                             OCC engine does, and it is much faster than one call where most prisms
                             touch nothing; the OCC target is judged against the faster OCC row.
  manifold3d batch union     per footprint CrossSection([shell, *holes]) (fill rule Positive: the
                             shell counter-clockwise, holes clockwise) .extrude(top - base)
                             .translate to the base, in the same local frame; one
                             Manifold.batch_boolean(Add); to_mesh64() (the result's double-precision
                             vertex and triangle arrays: the lazy union is evaluated here) and a
                             solid label per vertex from the triangles' connected components
                             (scipy), so the peer hands back separated solids as the walk does.
                             Its status must be NoError. Not timed, and not called at all:
                             Manifold.decompose(), whose cost in manifold3d 3.2.1 grows with
                             components x mesh size (bench/README.md has the figures).
  walk 2D (footprint union)  cityseam.union.walk2d.union_polygons on the (shell, holes) pairs.
  shapely unary_union (2D)   shapely Polygon per footprint + shapely.unary_union (GEOS).
Timing: the walk and the 2D engines run in this process, each peer in a forked child whose address
space is capped at 8 GiB, so that a peer that runs away in memory reports it instead of taking the
machine. Every module is imported before the clocks start, and every engine is called once on two
boxes where it is timed (the peers in their child: forking after manifold3d has started its threads
in the parent inflates the child's memory, so nothing of a peer runs before the fork). Every engine
of a set gets the same number of runs (--repeat; default 7 on sets under 1,000 parts, 3 under
15,000, 1 on Boston) and its best wall and best CPU time count (CPU: this process's user + system
time, all threads). manifold3d runs parallel on TBB threads (CPU time can exceed wall time on an idle
machine); the walk, OCC and shapely run on one core. On a shared machine the CPU ratio is the
steadier figure, the wall ratio what a user waits for on an idle one.
Per set and engine: wall and CPU time (s); peak RSS (MiB, the call's own high-water mark: the
kernel's counter is reset just before) and the rise of RSS above its level at the call's start (a
forked child starts with the parent's resident pages counted); the union volume (m^3, 2D rows: area
m^2); the number of solids (2D: polygons); its difference from the walk's volume (3D walk for the
3D rows, 2D walk for shapely), relative; the ratios peer / walk in wall and in CPU time.
OCC on Boston takes minutes and many GiB: only with --occ-boston.
Targets (issue 3): OCC / walk >= 20 and manifold3d / walk >= 1 on every set; Boston < 5 s, < 2 GiB;
the table ends with a line per target (met / not met / peer failed) and a line per peer whose volume
is off the walk's by more than 1e-6 (relative).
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
VOLUME_AGREE = 1e-6  # relative difference from the walk's volume (area) beyond which a peer is flagged


def _rss_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def measure(func, *args):
    """(result, (wall s, CPU s of this process), peak RSS MiB, rise MiB): the best of REPEAT runs.

    The rise is the peak over the RSS at the start; the previous run's result is dropped before the
    clock starts, so no run pays for freeing another's."""
    import time

    rss0 = _rss_mib()
    _reset_peak()
    best = (float("inf"), float("inf"))
    out = None
    for _ in range(REPEAT):
        out = None
        t0, c0 = time.perf_counter(), time.process_time()
        out = func(*args)
        best = (min(best[0], time.perf_counter() - t0), min(best[1], time.process_time() - c0))
    peak = _peak_mib()
    return out, best, peak, peak - rss0


MEM_LIMIT_GIB = 8.0


def _child(conn, func, args):
    import resource

    lim = int(MEM_LIMIT_GIB * 2 ** 30)
    resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    try:
        func(_two_boxes(), *args[1:])  # the peer's first-call set-up, in this process (see _warm_up)
        conn.send(("ok", measure(func, *args)))
    except MemoryError:
        conn.send(("failed", f"out of memory (> {MEM_LIMIT_GIB:g} GiB address space)"))
    except Exception as exc:  # report, do not lose the table
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))


def guarded(func, *args):
    """measure() in a forked child with an address-space limit, after one warm-up call of func on two
    boxes there; measure()'s 4-tuple or a reason string."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    a, b = ctx.Pipe()
    p = ctx.Process(target=_child, args=(b, func, args))
    p.start()
    p.join()
    if a.poll():
        _status, val = a.recv()
        return val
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


def run_occ_clusters(fps, tol):
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.solids import prism_solid

    volume, n = 0.0, 0
    for cluster in cluster_footprints(fps, tol):
        solids = [prism_solid(f) for f in cluster.footprints]
        fused = solids[0].multiFuse(solids[1:], tol.fuzzy) if len(solids) > 1 else solids[0]
        volume += fused.Volume
        n += len(fused.Solids)
    return volume, n


def _components(tri: np.ndarray, n_vert: int) -> int:
    """Connected components of a triangle mesh's vertices (tri: (m, 3) vertex indices)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    tri = np.asarray(tri, np.int64)
    rows, cols = np.r_[tri[:, 0], tri[:, 1]], np.r_[tri[:, 1], tri[:, 2]]
    graph = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(n_vert, n_vert))
    return int(connected_components(graph, directed=False)[0])


def run_manifold(fps, tol):
    import manifold3d as m3

    parts = []
    for f in fps:
        cs = m3.CrossSection([np.asarray(f.shell, float), *[np.asarray(h, float) for h in f.holes]])
        parts.append(cs.extrude(f.top - f.base).translate((0.0, 0.0, f.base)))
    union = m3.Manifold.batch_boolean(parts, m3.OpType.Add)
    mesh = union.to_mesh64()
    if union.status() != m3.Error.NoError:
        raise RuntimeError(f"manifold3d: {union.status()}")
    return union.volume(), _components(mesh.tri_verts, len(mesh.vert_properties))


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
    import scipy.sparse.csgraph  # noqa: F401
    import shapely  # noqa: F401
    from shapely.geometry import Polygon  # noqa: F401

    from cityseam.union import walk2d, walk3d  # noqa: F401
    from cityseam.union.cluster import cluster_footprints  # noqa: F401
    from cityseam.union.runner import unite  # noqa: F401
    from cityseam.union.solids import prism_solid  # noqa: F401  (FreeCAD's Part)


def _two_boxes() -> list[Footprint]:
    return [Footprint("w0", "w0", np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]), [], 0.0, 6.0),
            Footprint("w1", "w1", np.array([[2.0, 1.0], [7.0, 1.0], [7.0, 5.0], [2.0, 5.0]]), [], 0.0, 9.0)]


def _warm_up(tol):
    """One tiny call of every in-process engine before the clocks start (first-call set-up is not
    union work). The peers are only imported here and warmed in their own forked child (guarded):
    a child forked after manifold3d has run its TBB threads in the parent peaks far higher than the
    same union in a fresh process (bench/README.md has the figures)."""
    for run in (run_walk, run_walk2d, run_shapely):
        run(_two_boxes(), tol)


NAN_ROW = ((float("nan"), 0), (float("nan"), float("nan")), float("nan"), float("nan"))
REFERENCES = ("walk (3D, one joint walk)", "walk 2D (footprint union)")  # the rows the ratios are over
OCC_ROWS = ("OCC multiFuse, one call", "OCC multiFuse per cluster")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiles", default="8", help="OKC tiled n x n; a comma list (4,8) gives one set per n")
    ap.add_argument("--slabs", type=int, default=50)
    ap.add_argument("--sets", default="okc,tiled,slabs,boston")
    ap.add_argument("--no-boston", action="store_true")
    ap.add_argument("--occ-boston", action="store_true")
    ap.add_argument("--skip-occ", action="store_true")
    ap.add_argument("--skip-manifold", action="store_true")
    ap.add_argument("--runner", action="store_true", help="also time the per-cluster runner")
    ap.add_argument("--repeat", type=int, default=0, help="runs per engine, best counts (default: 7 on sets "
                    "under 1,000 parts, where one run of the walk is ~15 ms and noise-bound; 3 under 15,000, "
                    "where the first run pays for fresh memory; else 1)")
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
        for n in (int(t) for t in args.tiles.split(",")):
            data.append((f"OKC {n}x{n}", tile(okc, n)))
    if "slabs" in sets:
        data.append((f"{args.slabs * args.slabs} touching slabs", slabs(args.slabs)))
    if "boston" in sets and not args.no_boston:
        path = BOSTON if os.path.exists(BOSTON) else BOSTON_SHARED
        from bench_union import ingest_plain_ogr
        data.append(("Boston", ingest_plain_ogr(path, tol, "stories", 3.5)))
    rows = []
    header = (f"{'set':<20} {'parts':>6}  {'engine':<33} {'wall s':>8} {'CPU s':>8} {'peak MiB':>8} {'rise':>6} "
              f"{'volume m3 / area m2':>20} {'solids':>6} {'dV rel':>8} {'peer/walk':>9} {'CPU ratio':>9}")
    print(header, flush=True)
    ref = {}  # (set, 2D?) -> (times, volume) of the walk

    def show(row):
        label, n, eng, t, m, rise, v, k = row
        base = ref.get((label, "2D" in eng))
        is_ref = eng in REFERENCES
        rw = t[0] / base[0][0] if base and not is_ref else 1.0
        rc = t[1] / base[0][1] if base and base[0][1] > 0 and not is_ref else 1.0
        dv = (v - base[1]) / base[1] if base and base[1] else 0.0
        print(f"{label:<20} {n:>6}  {eng:<33} {t[0]:>8.3f} {t[1]:>8.3f} {m:>8.0f} {rise:>6.0f} {v:>20.3f} {k:>6} "
              f"{dv:>8.1e} {rw:>9.2f} {rc:>9.2f}", flush=True)

    def add(label, fps, eng, r):
        if isinstance(r, str):
            print(f"{label:<20} {len(fps):>6}  {eng}: {r}", flush=True)
            r = NAN_ROW
        (v, k, *_), t, m, rise = r
        rows.append((label, len(fps), eng, t, m, rise, v, k))
        show(rows[-1])
        return rows[-1]

    global REPEAT
    for label, fps in data:
        REPEAT = args.repeat or (7 if len(fps) < 1000 else 3 if len(fps) < 15000 else 1)  # same for every engine
        r = measure(run_walk, fps, tol)
        ref[(label, False)] = (r[1], r[0][0])
        add(label, fps, REFERENCES[0], r)
        if args.runner:
            r = measure(run_walk_runner, fps, tol)
            add(label, fps, f"walk (pipeline runner, {r[0][2]} failed)", r)
        if not args.skip_occ and (label != "Boston" or args.occ_boston):
            add(label, fps, OCC_ROWS[0], guarded(run_occ, fps, tol))
            add(label, fps, OCC_ROWS[1], guarded(run_occ_clusters, fps, tol))
        if not args.skip_manifold:
            add(label, fps, "manifold3d batch union", guarded(run_manifold, fps, tol))
        r = measure(run_walk2d, fps, tol)
        ref[(label, True)] = (r[1], r[0][0])
        add(label, fps, REFERENCES[1], r)
        add(label, fps, "shapely unary_union (2D)", measure(run_shapely, fps, tol))
    print("\n" + header)
    for row in rows:
        show(row)
    print("peer/walk: wall time of the peer over the walk's wall time in the same set (3D rows: over the 3D walk,"
          " shapely: over the 2D walk); CPU ratio: the same in CPU time; > 1 means the walk is faster."
          " dV rel: (peer volume - walk volume) / walk volume (2D: areas).")
    print("\ntargets (issue 3):")
    for label, _fps in data:
        walk_t = ref[(label, False)][0]
        for what, need, engines in (("OCC / walk >= 20", 20.0, OCC_ROWS),
                                    ("manifold3d / walk >= 1", 1.0, ("manifold3d batch union",))):
            mine = [r for r in rows if r[0] == label and r[2] in engines]
            if not mine:
                continue
            ok = [r for r in mine if r[3][0] == r[3][0]]  # nan: the peer failed
            if not ok:
                print(f"  {label:<20} {what:<24} peer failed (walk {walk_t[0]:.3f} s)")
                continue
            best = min(ok, key=lambda r: r[3][1])  # the fastest way of the peer counts
            rw, rc = best[3][0] / walk_t[0], best[3][1] / walk_t[1] if walk_t[1] > 0 else float("inf")
            state = "met" if rw >= need else ("met in CPU time" if rc >= need else "NOT met")
            way = f" ({best[2]})" if len(engines) > 1 else ""
            print(f"  {label:<20} {what:<24} wall {rw:8.2f}  CPU {rc:8.2f}  {state}{way}")
    for label, _n, eng, t, m, _rise, _v, _k in rows:
        if label == "Boston" and eng.startswith("walk (3D"):
            ok = t[0] < 5.0 and m < 2048
            print(f"  Boston walk < 5 s and < 2 GiB: {t[0]:.2f} s wall ({t[1]:.2f} s CPU), {m:.0f} MiB: "
                  f"{'met' if ok else ('met in CPU time' if t[1] < 5.0 and m < 2048 else 'NOT met')}")
    for label, _n, eng, _t, _m, _rise, v, _k in rows:
        base = ref.get((label, "2D" in eng))
        if base and eng not in REFERENCES and v == v and abs(v - base[1]) > VOLUME_AGREE * abs(base[1]):
            print(f"  {label:<20} {eng}: volume {v:.3f} differs from the walk's {base[1]:.3f} by more than "
                  f"{VOLUME_AGREE:g} (relative)")


if __name__ == "__main__":
    main()
