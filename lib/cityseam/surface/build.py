"""The seamless surface: terrain TIN + building shells -> one watertight, oriented surface.

:func:`build_surface` runs the steps, each in its own module of :mod:`cityseam.surface`:
place the buildings (:mod:`.placing`), make the curves (:mod:`.curves`), the size field
(:mod:`.sizing`), discretise the curves (:mod:`.curves`), mesh the domains (:mod:`.meshing`),
assemble the meshes (:mod:`.assembling`), check the surface and report (:mod:`.checks`).

Method (Camelli, Lien et al. 2012, §3.2, with quality meshing instead of the paper's plain
retriangulation):

1. Every building is placed on the ground: z0 = the ground reference (min/mean/max/centroid of
   the ground under its footprint); its bottom faces (z = 0) are dropped, the vertices of its
   bottom outlines move to the ground height, so every wall reaches exactly down to the terrain.
2. Every polyhedron edge and every terrain-boundary edge becomes a *curve*, discretised once
   (graded by the size field h = min(max_edge, near_edge + grading * distance to the nearest
   bottom outline)) and shared by the two surfaces on its sides: the seam curves (bottom
   outlines) are shared by the terrain and the walls, so the seam is conforming by construction
   (no T-junctions, gaps or overlaps), on slopes and ridges alike, because seam points get their
   height from the ground in both.
3. The terrain (boundary polygon minus the bottom outlines, courtyards kept) and every remaining
   building face (in its own plane: a wall is a 2D domain whose bottom edge follows the terrain)
   are meshed as 2D domains with their boundary points fixed. Where the mesher still inserts a
   boundary point (it refines near very short edges), the point is added to the shared curve and
   the face on the other side is re-meshed (or, for the terrain, its boundary triangle is split).
4. The surface is checked every run: one boundary loop, every other edge in exactly two
   triangles, consistent orientation, no degenerate triangles, no self-intersection between
   triangles of different patches (terrain/buildings, floating parts) found through a spatial grid.

Triangulator ([terrain] triangulator, default "cdt"): :mod:`cityseam.mesh2d.tri2d`, in this process: every
domain (the terrain and each building face) gets a constrained Delaunay triangulation (the CDT
library, MPL-2.0: results and the library itself may be shipped commercially), graded quadtree
seeds, Delaunay refinement with off-centres and frontal points (boundary segments are never split,
so no boundary point is ever inserted and the seam needs no re-meshing rounds), then
density-weighted ODT smoothing. The compiled engine (:mod:`cityseam.native`, built by make setup)
meshes the domains one by one on all cores; without it tri2d's numpy rounds pack them into one
plane. "netgen" keeps Netgen's 2D mesher (netgen.geom2d, LGPL) in two child processes
(cityseam.core.child; the pipeline process may hold FreeCAD's OpenCASCADE); the CDT's rejects
(touching or crossing boundary segments) also go there. Their triangle counts, quality and times are
measured in bench/README.md (bench/bench_surface.py --triangulator).
Shewchuk's Triangle is not used: its licence forbids commercial use without the author's permission.
Sizes: the size field grades from near_edge at the seams, down to short edges and down to the width
of narrow gaps between seams that share no vertex (so a 0.5 m strip between two buildings is meshed
at ~0.5 m instead of with slivers); gaps narrower than max(min_edge, 0.02 near_edge) are treated
as touching (the smaller building is left out and the place is reported). The footprint stage
snaps parts closer than [footprints] snap_gap (5 cm) together (:mod:`cityseam.footprints.gaps`), so such gaps
reach this stage only when that is turned off. It also simplifies outlines ([footprints] simplify,
0.1 m, :mod:`cityseam.footprints.simplify`): a round facade digitised every 0.2 m would otherwise be 0.2 m wall
panels, each meshed with triangles that small up its whole height. A wedge of terrain with a
sharp angle where two buildings touch at a point has no good triangulation at its tip (an angle of
2 deg caps Qt at 0.07): the footprint stage fills such tips ([footprints] fill_wedge_angle,
:mod:`cityseam.footprints.wedges`), so they do not reach this stage.

Shapes: xy (n,2), points (n,3) float64 in the local frame (m); faces (m,3) int64.
"""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from cityseam.core.geometry import (
    triangle_areas,
    triangle_measures,
)
from cityseam.core.heap import retained_heap
from cityseam.core.model import Building, Cancelled, CitySeamError, Surface, no_progress, paused_gc
from cityseam.core.tolerances import Tolerances
from cityseam.surface.assembling import assemble, compact, harvest, misses, orient, repair_t_junctions
from cityseam.surface.checks import broken_edges, check_surface, grid_cell, self_intersections, terrain_fit
from cityseam.surface.curves import Edges, Points, discretise, runs
from cityseam.surface.meshing import NETGEN_TRIANGULATOR, Domain, curves_of, mesh_domains, tri2d_name
from cityseam.surface.placing import (
    face_frames,
    face_loops,
    ground_references,
    hairline_gaps,
    needed_lifts,
    patch_word,
    prepare,
    slivers,
    touching,
)
from cityseam.surface.sizing import SizeField


def build_surface(buildings: list[Building], ground, boundary: np.ndarray, cfg_terrain: dict,
                  cfg_fp: dict, tol: Tolerances, progress=no_progress, cancel=None) -> tuple[Surface, dict]:
    """The seamless surface of terrain and buildings, and the report's "surface" section.

    buildings: united buildings at base 0 (polyhedra + bottom outlines); ground: anything with
    ``sample((n,2)) -> (n,)``; boundary: (k,2) CCW polygon (local frame), the terrain's outer
    edge, whose vertices are kept; cfg_terrain: near_edge, max_edge, grading; cfg_fp:
    ground_reference. Raises CitySeamError when a building lies outside the boundary or the
    result fails its checks badly (the report still lists every count).
    """
    # it makes a million small objects and no cycles, and large arrays by the thousand
    with paused_gc(), retained_heap():
        return _build_surface(buildings, ground, boundary, cfg_terrain, cfg_fp, tol, progress, cancel)


def _build_surface(buildings, ground, boundary, cfg_terrain, cfg_fp, tol, progress, cancel):
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    near = float(cfg_terrain.get("near_edge", 2.0))
    hmax = float(cfg_terrain.get("max_edge", 50.0))
    grading = float(cfg_terrain.get("grading", 0.3))
    how = cfg_fp.get("ground_reference", "min")
    res = (getattr(ground, "report", {}) or {}).get("resolution_m") or near
    boundary = np.asarray(boundary, dtype=float).reshape(-1, 2)
    if len(boundary) < 3:
        raise CitySeamError("terrain boundary: needs at least 3 vertices")
    from cityseam.core.geometry import ring_area
    if ring_area(boundary) <= 0:
        boundary = boundary[::-1]
    notes: list[str] = []

    def check_cancel():
        if cancel is not None and cancel.cancelled:
            raise Cancelled("cancelled by the user")

    # ---------------- 1. placement -----------------------------------------------------------
    progress("placing buildings on the ground", 0.0)
    import shapely

    bpoly = shapely.Polygon(boundary)
    P = Points()
    edges = Edges()  # every loop's edges; they become the curves when the placement is done
    ground_vid: dict[tuple[int, int], int] = {}  # snapped (x, y) of bottom vertices -> global id
    domains: list[Domain] = []
    seams: list[range] = []  # terrain loops: edges with the terrain on the left
    patch_names = ["terrain"]
    used_names = {"terrain"}
    lifted = []
    building_info = []
    on_ground = []  # the bottom vertices' (k,3) rows in P, whose z the ground gives
    q = tol.precision

    thr = max(tol.min_edge, 0.01 * near)
    prepared = prepare(buildings, tol, thr)
    collapsed = sum(p[3] for p in prepared)
    # the three searches at once (shapely's array calls release the GIL), each over all buildings:
    # slivers are within one building and gaps between two, so those of buildings left out by an
    # earlier search are dropped afterwards (the same results as searching only the others)
    with ThreadPoolExecutor(max_workers=3) as ex:
        jobs = [ex.submit(touching, buildings, prepared, tol),
                ex.submit(slivers, buildings, prepared, {}, tol.min_edge),
                ex.submit(hairline_gaps, buildings, prepared, {}, max(tol.min_edge, 0.05 * near))]
        excluded = jobs[0].result()
        excluded.update({k: v for k, v in jobs[1].result().items() if k not in excluded})
        gaps = [g for g in jobs[2].result() if not any(bid in excluded for bid in g["buildings"])]
    # the narrowest gaps are treated as touching: a terrain strip a few mm wide between two
    # near-parallel walls can only be meshed with slivers (Cape Town: 1.35 mm between two OSM
    # outlines gave 8 triangles below Qt 0.1 and 4 degenerate ones); wider gaps get sizes graded
    # down to their width (SizeField)
    hair = max(tol.min_edge, 0.02 * near)
    area_of = {b.bid: p[2].area for b, p in zip(buildings, prepared)}
    for g in gaps:
        g["treated_as"] = "gap (sizes graded down to its width)"
        if g["gap_m"] < hair:
            small = min(g["buildings"], key=lambda bid: area_of[bid])
            other = [x for x in g["buildings"] if x != small][0]
            g["treated_as"] = f"touching (narrower than {hair:g} m): building {small} left out"
            excluded.setdefault(small, f"its footprint is {g['gap_m']} m from building {other}, narrower than "
                                       f"{hair:g} m (max(min_edge, 0.02 near_edge)): treated as touching, and "
                                       f"touching separate buildings cannot be stitched (unite them, or snap "
                                       f"them together in the footprints); left out of the seamless surface")
    placed = [k for k, b in enumerate(buildings) if b.bid not in excluded]
    z0 = ground_references([prepared[k][2] for k in placed], ground, how, max(res / 2.0, near)) if placed else []
    lift = needed_lifts([prepared[k][0] for k in placed], z0, ground, res, max(0.25 * near, 10 * tol.min_edge), tol)
    z0s, lifts = dict(zip(placed, np.asarray(z0).tolist())), dict(zip(placed, lift.tolist()))
    frames = face_frames([prepared[k][0] for k in placed])
    shapely.prepare(bpoly)
    inside = dict(zip(placed, shapely.contains(bpoly, [prepared[k][2] for k in placed]).tolist()))
    later = []  # per polyhedron: (its seam edges (a, b), (gid, faces, patch, normals, us, vs, origins) or None)
    for kb, (b, (per_poly, bottoms, fp_geom, _)) in enumerate(zip(buildings, prepared)):
        check_cancel()
        if b.bid in excluded:
            continue
        name = patch_word(b.bid)
        k = 1
        while name in used_names:
            k += 1
            name = f"{patch_word(b.bid)}_{k}"
        used_names.add(name)
        patch_id = len(patch_names)
        patch_names.append(name)
        if not inside[kb]:
            raise CitySeamError(f"building {b.bid}: its footprint is not inside the terrain boundary "
                                f"(bounds {tuple(round(v, 1) for v in fp_geom.bounds)})")
        z0, lift = z0s[kb], lifts[kb]
        if lift > 0:
            z0 += lift
            lifted.append({"building": b.bid, "lift_m": round(float(lift), 3)})
        building_info.append({"building": b.bid, "patch": name, "z0": float(z0)})

        # ---------------- 2. vertices, curves and face domains --------------------------------
        for poly, V, is_bottom, normals in per_poly:
            bottom_v = np.abs(V[:, 2]) <= tol.precision
            gid = np.full(len(V), -1, dtype=np.int64)
            # bottom vertices: merged by snapped xy (shared with the terrain), height from the ground
            bi = np.nonzero(bottom_v)[0]
            if len(bi):
                keys = list(map(tuple, np.round(V[bi, :2] / q).astype(np.int64).tolist()))
                fresh = {}
                for j, kk in zip(bi, keys):
                    if kk not in ground_vid and kk not in fresh:
                        fresh[kk] = j
                if fresh:
                    js = np.array(list(fresh.values()))
                    fresh_xyz = np.zeros((len(js), 3))  # z from the ground after the loop
                    fresh_xyz[:, :2] = V[js, :2]
                    ids = P.add(fresh_xyz)
                    on_ground.append(fresh_xyz)
                    for kk, g in zip(fresh, ids.tolist()):
                        ground_vid[kk] = g
                gid[bi] = [ground_vid[kk] for kk in keys]
            oi = np.nonzero(~bottom_v)[0]
            if len(oi):
                gid[oi] = P.add(V[oi] + np.array([0.0, 0.0, z0]))
            # seam curves: directed edges of the bottom faces not shared by two bottom faces
            directed = {}
            for face, bot in zip(poly.faces, is_bottom):
                if not bot:
                    continue
                for loop in face:
                    loop = gid[np.asarray(loop)].tolist()
                    for a_, b_ in zip(loop, loop[1:] + loop[:1]):
                        if a_ == b_:
                            continue
                        if (b_, a_) in directed:
                            del directed[(b_, a_)]
                        else:
                            directed[(a_, b_)] = True
            # the bottom face is seen from below: the terrain lies to the left seen from above
            seam_ab = ([a_ for a_, _ in directed], [b_ for _, b_ in directed])
            faces, skipped, us, vs = next(frames)
            notes += [f"building {b.bid}: a face without area was skipped"] * skipped
            if not faces:
                later.append((seam_ab, None))
                continue
            origins = V[[poly.faces[f][0][0] for f in faces]] + np.array([0, 0, z0])
            later.append((seam_ab, (gid, [poly.faces[f] for f in faces], patch_id, normals[faces], us, vs, origins)))
        n_given = len(b.bottom_outlines)
        n_found = sum(len(lp) for lp in bottoms)
        if n_given and n_given != n_found:
            notes.append(f"building {b.bid}: {n_found} bottom loop(s) in the polyhedra, "
                         f"{n_given} bottom outline loop(s) given")

    # every polyhedron's seam edges, then its faces' loops and domains, in the placement's order
    # (which numbers the curves); the faces' loops of all polyhedra in one call
    loops_of = iter(face_loops([rest[:2] for _, rest in later if rest is not None]))
    frame_rows = [np.zeros((1, 4, 3))]  # each domain's (origin, u, v, normal), the terrain's zeros
    face_edges = []  # each face domain's edges: (first, end), in the domains' order
    for seam_ab, rest in later:
        seams.append(edges.add(*seam_ab, True))
        if rest is None:
            continue
        _, _, patch_id, normals, us, vs, origins = rest
        kept = []
        for f, (loops, n, u, v, origin) in enumerate(zip(next(loops_of), normals, us, vs, origins)):
            e0 = len(edges.a)
            loops = edges.add_loops(loops)
            if loops:
                face_edges.append((e0, len(edges.a)))
                domains.append(Domain(kind="face", patch=patch_id, loops=loops, origin=origin, u=u, v=v,
                                       normal=n, maxh=hmax))
                kept.append(f)
        if kept:
            frame_rows.append(np.stack([origins, us, vs, normals], axis=1)[kept])
    del later
    frames = np.concatenate(frame_rows, dtype=float)
    tables = {a: np.ascontiguousarray(frames[:, k]) for k, a in enumerate(("origin", "u", "v", "normal"))}
    del frames, frame_rows

    if on_ground:  # the bottom vertices' heights, in one call (P holds these arrays)
        z = ground.sample(np.concatenate([xyz[:, :2] for xyz in on_ground]))
        for xyz, zk in zip(on_ground, np.split(z, np.cumsum([len(xyz) for xyz in on_ground])[:-1])):
            xyz[:, 2] = zk

    # terrain boundary: vertices kept, curves on the ground
    bids = P.add(np.c_[boundary, ground.sample(boundary)])
    bids = bids.tolist()
    terrain_loop = [edges.add(bids, bids[1:] + bids[:1], True)]
    domains.insert(0, Domain(kind="terrain", patch=0, loops=[terrain_loop, seams], maxh=hmax))
    curves = edges.to_curves(P.n, domains)
    seam_curves = [c for c, _ in domains[0].loops[1]]
    timings["place"] = time.perf_counter() - t_start

    # ---------------- 3. size field and curve discretisation ----------------------------------
    t0 = time.perf_counter()
    X = P.array()
    # each face's curves in loop order (its edges are consecutive): one flat array and the counts
    e0, e1 = np.array(face_edges, dtype=np.int64).reshape(-1, 2).T
    face_curves = (edges.curve_of[runs(e0, e1 - e0)], e1 - e0)
    size = SizeField(X, curves, seam_curves, near, hmax, grading, floor=hair, face_curves=face_curves, face_floor=thr)
    # the terrain's curves first: its mesh (the largest domain) starts while the faces' other
    # curves are discretised and their inputs prepared (mesh_domains); the curves come out the same
    in_terrain = np.zeros(len(curves), dtype=bool)
    in_terrain[curves_of(domains[0])] = True
    h_known = np.concatenate(discretise(curves, X, P, ground, size, idx=np.flatnonzero(in_terrain)))
    rest = [np.flatnonzero(~in_terrain)]  # emptied once they are discretised
    timings["discretise"] = time.perf_counter() - t0
    check_cancel()

    def discretise_rest():  # their ends are points of X, whose sizes h_known holds
        t1 = time.perf_counter()
        _, h_new = discretise(curves, X, P, ground, size, h_known[:len(X)], idx=rest.pop())
        timings["discretise"] += time.perf_counter() - t1
        return h_new

    # ---------------- 4. meshing rounds -----------------------------------------------------
    t0, t_disc = time.perf_counter(), timings["discretise"]
    stats = {"collapsed_short_edges": collapsed, "inserted_boundary_points": 0, "remeshed_faces": 0,
             "split_triangles": 0, "fallback_faces": 0}
    todo = list(range(len(domains)))
    optsteps = int(cfg_terrain.get("netgen_optsteps", 3))  # not a schema key: benchmarks only
    triangulator = str(cfg_terrain.get("triangulator", "cdt"))
    if triangulator == "cdt":
        from cityseam.mesh2d import tri2d
        if not tri2d.available():
            notes.append("the pythoncdt package is missing: Netgen meshes the surface (slower)")
            triangulator = "netgen"
        elif not tri2d.native.available():
            notes.append("the compiled mesher is not built (make native): the numpy mesher ran (slower)")
    if triangulator not in ("cdt", "netgen"):
        raise CitySeamError(f"[terrain] triangulator = {triangulator!r}: allowed are 'cdt' and 'netgen'")
    changed: set[int] = set()  # the curves that got points from the meshes (harvest)
    for rnd in range(3):
        if not todo:
            break
        X = P.array()
        mesh_domains(domains, todo, curves, X, size, h_known, grading, optsteps, ground, progress, cancel, stats, notes,
              triangulator, before_faces=discretise_rest if rest else None, points=P, tables=tables)
        inserted = harvest(domains, todo, curves, P, ground, tol)
        changed.update(inserted)
        stats["inserted_boundary_points"] += sum(inserted.values())
        if rnd == 2 or not inserted:
            break
        todo = [d for d, dom in enumerate(domains) if dom.kind == "face" and
                any(ci in inserted for loop in dom.loops for ci, _ in loop) and misses(dom, curves)]
        stats["remeshed_faces"] += len(todo)
    timings["mesh"] = time.perf_counter() - t0 - (timings["discretise"] - t_disc)

    # ---------------- 5. assembly ------------------------------------------------------------
    t0 = time.perf_counter()
    V, F, Pt, counts = assemble(domains, curves, P.array(), ground, stats, changed, tables)
    # the self-intersection check (compiled, the GIL released) on a thread from here on, its grid
    # cell from about 100,000 of the triangles: the count depends on neither the orientation nor
    # the vertex numbering, so it runs while those are settled and the other checks are taken
    ex = ThreadPoolExecutor(max_workers=1)
    try:
        sample = F[::max(1, len(F) // 100_000)]
        crossings = ex.submit(self_intersections, V, F, Pt, grid_cell(triangle_areas(V, sample)))
        # orient: terrain up, faces along their outward normal
        F = orient(V, F, domains, counts, normal=tables["normal"])
        V, F = compact(V, F)
        F, Pt, repaired, edges = repair_t_junctions(V, F, Pt, tol)
        stats["t_junctions_repaired"] = repaired
        if repaired:  # triangles split: the check again, on the surface as it now is
            crossings.cancel()
            crossings = ex.submit(self_intersections, V, F, Pt, grid_cell(triangle_areas(V, sample)))
        surface = Surface(vertices=V, faces=F, patch=Pt, patch_names=patch_names)
        timings["assemble"] = time.perf_counter() - t0

        # ---------------- 6. checks and report -------------------------------------------------
        t0 = time.perf_counter()
        from .quality import qt_statistics

        # the triangles' measures, the other checks, the Qt statistics and the terrain fit are
        # taken here meanwhile
        area, q, nz = triangle_measures(surface.vertices, surface.faces)
        qt = qt_statistics(surface, q, nz)
        fit = terrain_fit(surface, ground)
        report = check_surface(surface, tol, q, edges, area, crossings)
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
    report["terrain_fit"] = fit
    timings["check"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    report.update({
        "triangulator": NETGEN_TRIANGULATOR if triangulator == "netgen" else tri2d_name(),
        "buildings": len(buildings),
        "ground_reference": how,
        "lifted": lifted,
        "excluded": [{"building": k, "reason": v} for k, v in excluded.items()],
        "hairline_gaps": gaps,
        "seam": stats,
        "notes": notes,
        "timings": {k: round(v, 3) for k, v in timings.items()},
    })
    report["qt"] = qt
    # where the worst triangles are (users fix those places in their data): typically a terrain
    # triangle between boundary points at a corner sharper than ~6 degrees in an outline
    bad = np.flatnonzero(q < 0.1)
    bad = bad[np.argsort(q[bad])][:20]
    c = surface.vertices[surface.faces[bad]].mean(axis=1)
    report["poor_triangles"] = [{"patch": patch_names[int(surface.patch[i])], "qt": round(float(q[i]), 4),
                                 "at_local_xy": [round(float(x), 3), round(float(y), 3)]}
                                for i, (x, y) in zip(bad.tolist(), c[:, :2].tolist())]
    if report["non_manifold_edges"] or report["inconsistent_edges"]:
        report["broken_edges"] = broken_edges(surface)
    progress("surface done", 1.0)
    return surface, report
