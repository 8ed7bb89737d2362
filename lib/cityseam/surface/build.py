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

from cityseam.core.geometry import triangle_areas, triangle_measures
from cityseam.core.heap import retained_heap
from cityseam.core.model import Building, Cancelled, CitySeamError, Surface, no_progress, paused_gc
from cityseam.core.tolerances import Tolerances
from cityseam.surface.assembling import assemble, compact, harvest, misses, orient, repair_t_junctions
from cityseam.surface.checks import (
    broken_edges,
    check_surface,
    grid_cell,
    poor_triangles,
    self_intersections,
    terrain_fit,
)
from cityseam.surface.curves import discretise, make_curves
from cityseam.surface.meshing import NETGEN_TRIANGULATOR, choose_triangulator, curves_of, mesh_domains, tri2d_name
from cityseam.surface.placing import ccw_boundary, exclusions, place_buildings, prepare
from cityseam.surface.sizing import SizeField


def build_surface(buildings: list[Building], ground, boundary: np.ndarray, cfg_terrain: dict,
                  cfg_fp: dict, tol: Tolerances, progress=no_progress, cancel=None,
                  landcover=None) -> tuple[Surface, dict]:
    """The seamless surface of terrain and buildings, and the report's "surface" section.

    buildings: united buildings at base 0 (polyhedra + bottom outlines); ground: anything with
    ``sample((n,2)) -> (n,)``; boundary: (k,2) CCW polygon (local frame), the terrain's outer
    edge, whose vertices are kept; cfg_terrain: near_edge, max_edge, grading; cfg_fp:
    ground_reference. Raises CitySeamError when a building lies outside the boundary, or when the
    result fails its checks: non-manifold or inconsistently oriented edges, more than one boundary
    loop (the error names the buildings and places, and carries ``surface`` and ``report``: every
    count), or degenerate triangles. Vertices that coincide on the snap grid are merged in a surface
    that passes (the checks counted on them merged). landcover: a :class:`cityseam.landcover.LandCover`
    whose classes are imprinted into the terrain, each its own patch terrain_<name> (report "landcover");
    the classes with flatten are level (:func:`cityseam.landcover.flatten.levelled`, report "flattened").
    """
    # it makes a million small objects and no cycles, and large arrays by the thousand
    with paused_gc(), retained_heap():
        return _build_surface(buildings, ground, boundary, cfg_terrain, cfg_fp, tol, progress, cancel, landcover)


def _build_surface(buildings, ground, boundary, cfg_terrain, cfg_fp, tol, progress, cancel, landcover=None):
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    near = float(cfg_terrain.get("near_edge", 2.0))
    hmax = float(cfg_terrain.get("max_edge", 50.0))
    grading = float(cfg_terrain.get("grading", 0.3))
    how = cfg_fp.get("ground_reference", "min")
    res = (getattr(ground, "report", {}) or {}).get("resolution_m") or near
    boundary = ccw_boundary(boundary)
    notes: list[str] = []

    def check_cancel():
        if cancel is not None and cancel.cancelled:
            raise Cancelled("cancelled by the user")

    # 1. place the buildings
    progress("placing buildings on the ground", 0.0)
    thr = max(tol.min_edge, 0.01 * near)  # walls narrower and steps lower than this are collapsed
    prepared = prepare(buildings, tol, thr)
    excluded, gaps, hair = exclusions(buildings, prepared, tol, near)
    lc_report = regions = None
    if landcover is not None and landcover.classes:  # the class vertices on outlines made building vertices
        buildings, prepared, excluded, gaps, hair, regions, lc_report = _landcover_regions(
            landcover, buildings, prepared, excluded, boundary, near, thr, tol)
        from cityseam.landcover.flatten import levelled

        ground, lc_report["flattened"] = levelled(ground, regions, 2 * tol.precision, min(res, near))
    site = place_buildings(buildings, prepared, excluded, ground, boundary, how, res, near, hmax, tol, notes,
                           check_cancel)
    if regions is not None:
        from cityseam.landcover.imprint import imprint

        lc_report.update(imprint(site, regions, ground, tol, list(site.domains[0].loops[1])))
    # 2. make the curves
    curves, seam_curves, face_curves = make_curves(site.edges, site.points.n, site.domains, site.face_edges)
    if regions is not None:  # the sizes grade from every seam and class edge
        outer = {c for c, _ in site.domains[0].loops[0]}
        seam_curves = sorted({c for dom in site.domains if dom.kind == "terrain" for loop in dom.loops
                              for c, _ in loop} - outer)
    timings["place"] = time.perf_counter() - t_start
    # 3. the size field, and the terrain's curves discretised (the faces' when their mesh inputs are made)
    t0 = time.perf_counter()
    X = site.points.array()
    size = SizeField(X, curves, seam_curves, near, hmax, grading, floor=hair, face_curves=face_curves, face_floor=thr)
    h_known, face_curves_later = _discretise_terrain_first(curves, X, site, ground, size, timings)
    timings["discretise"] = time.perf_counter() - t0
    check_cancel()
    # 4. mesh the domains
    t0, t_disc = time.perf_counter(), timings["discretise"]
    stats = {"collapsed_short_edges": sum(p[3] for p in prepared), "inserted_boundary_points": 0,
             "remeshed_faces": 0, "split_triangles": 0, "fallback_faces": 0}
    optsteps = int(cfg_terrain.get("netgen_optsteps", 3))  # not a schema key: benchmarks only
    triangulator = choose_triangulator(cfg_terrain, notes)
    changed = _mesh_rounds(site, curves, size, h_known, face_curves_later, grading, optsteps, ground, progress,
                           cancel, stats, notes, triangulator, tol)
    timings["mesh"] = time.perf_counter() - t0 - (timings["discretise"] - t_disc)
    # 5. assemble, 6. check
    surface, report, q, qt = _assemble_and_check(site, curves, ground, stats, changed, tol, timings)
    timings["total"] = time.perf_counter() - t_start
    # 7. report
    report.update({
        "triangulator": NETGEN_TRIANGULATOR if triangulator == "netgen" else tri2d_name(),
        "buildings": len(buildings),
        "ground_reference": how,
        "lifted": site.lifted,
        "excluded": [{"building": k, "reason": v} for k, v in excluded.items()],
        "hairline_gaps": gaps,
        "seam": stats,
        "notes": notes,
        "timings": {k: round(v, 3) for k, v in timings.items()},
    })
    report["qt"] = qt
    if lc_report is not None:
        lc_report["qt"] = _class_qt(surface, q, lc_report["patches"])
        report["landcover"] = lc_report
    report["poor_triangles"] = poor_triangles(surface, q)
    if report["non_manifold_edges"] or report["inconsistent_edges"]:
        report["broken_edges"] = broken_edges(surface)
    if report["non_manifold_edges"] or report["inconsistent_edges"] or report["boundary_loops"] != 1:
        err = CitySeamError(broken_message(surface, report, tol))
        err.surface, err.report = surface, report  # for a caller that looks at the place (tests, the workbench)
        raise err
    if report["degenerate"]:
        raise CitySeamError(degenerate_message(surface, q, tol, buildings, report["degenerate"]))
    surface = _welded(surface, report, tol)
    progress("surface done", 1.0)
    return surface, report


def degenerate_message(surface: Surface, q: np.ndarray, tol: Tolerances, buildings: list[Building], count: int,
                       limit: int = 5) -> str:
    """The error for a surface with ``count`` degenerate triangles (Qt q (m,) below 1e-3 or area at
    most precision^2, as :func:`cityseam.surface.checks.check_surface` counts them): where the
    worst ``limit`` are (patch, centroid in the local frame, m), the buildings nearest to them (id
    and member footprints), and how far each rises over its width (a cliff or an absurd DEM value
    under a terrain triangle: ground steeper than the mesh's sizes can follow). No volume mesher
    gets such a surface (Gmsh's HXT does not finish on it)."""
    from scipy.spatial import cKDTree

    V, F = surface.vertices, surface.faces
    area = triangle_areas(V, F)
    bad = np.flatnonzero((q < 1e-3) | (area <= tol.precision ** 2))
    bad = bad[np.argsort(q[bad], kind="stable")][:limit]
    outline = [(k, np.asarray(o, float)[:, :2]) for k, b in enumerate(buildings) for o in b.bottom_outlines]
    tree = cKDTree(np.concatenate([o for _, o in outline])) if outline else None
    owner = np.concatenate([np.full(len(o), k) for k, o in outline]) if outline else None
    places, near = [], []
    for i in bad.tolist():
        T = V[F[i]]
        c = T.mean(axis=0)
        rise = float(np.ptp(T[:, 2]))
        width = float(np.max(np.ptp(T[:, :2], axis=0)))
        places.append(f"{surface.patch_names[int(surface.patch[i])]} at local ({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}) "
                      f"(Qt {q[i]:.1e}; it rises {rise:.1f} m over {width:.2f} m)")
        if tree is not None:
            b = buildings[int(owner[tree.query(c[:2])[1]])]
            near.append(f"{b.bid} ({', '.join(map(str, b.members[:3]))}{', ...' if len(b.members) > 3 else ''})")
    where = "; ".join(places)
    nearest = f"; nearest buildings: {', '.join(dict.fromkeys(near))}" if near else ""
    return (f"the surface has {count} degenerate triangles (Qt below 0.001 or no area), not handed to a volume "
            f"mesher; worst: {where}{nearest}. On the terrain this is ground steeper than the mesh can follow "
            f"(a cliff or a wrong DEM value there): fix the DEM or leave those buildings out")


def broken_message(surface: Surface, report: dict, tol: Tolerances, limit: int = 5) -> str:
    """The error for a surface that fails its edge checks (report: :func:`check_surface`'s counts,
    with "broken_edges" when there are non-manifold or inconsistent edges): the counts, and where
    (patch = building_<id> or terrain, local frame m) up to ``limit`` of the broken edges and of the
    boundary loops besides the outer one are. No later stage can close or mesh such a surface (the
    domain's closing wants one boundary loop, the volume meshers a 2-manifold)."""
    places = [f"{e['kind']} edge of {'/'.join(e['patches'])} at local "
              f"({', '.join(f'{x:.3f}' for x in e['at_local_xyz'])})" for e in report.get("broken_edges", [])[:limit]]
    if report["boundary_loops"] != 1:
        places += [f"a boundary loop of {n} edges by {name} at local ({x:.3f}, {y:.3f}, {z:.3f})"
                   for n, name, (x, y, z) in _inner_loops(surface, tol)[:limit]]
    places = list(dict.fromkeys(places))
    return (f"the surface fails its checks ({report['non_manifold_edges']} non-manifold edges, "
            f"{report['inconsistent_edges']} inconsistently oriented edges, {report['boundary_loops']} boundary "
            f"loops where the terrain's outer edge is the only one), not handed on: {'; '.join(places)}. "
            f"Look at the footprints there (report.json \"footprints\" says what was repaired)")


def _inner_loops(surface: Surface, tol: Tolerances) -> list:
    """The boundary loops other than the longest (the terrain's outer edge), on the vertices merged
    on the snap grid: [(edges, patch names of the triangles along it, its first point (3,))], the
    longest first."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from cityseam.surface.checks import edge_table, merge_coincident

    V, F, patch = surface.vertices, np.asarray(surface.faces, np.int64), np.asarray(surface.patch)
    merged = merge_coincident(V, F, tol.precision)
    if merged is not None:
        F, patch = merged[0], patch[merged[3]]
    once = edge_table(F)[0]
    if not len(once):
        return []
    nodes, inv = np.unique(once, return_inverse=True)
    inv = inv.reshape(-1, 2)
    _, lab = connected_components(coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])),
                                             shape=(len(nodes), len(nodes))), directed=False)
    sizes = np.bincount(lab[inv[:, 0]])
    out = []
    for c in np.argsort(-sizes, kind="stable")[1:].tolist():
        e = once[lab[inv[:, 0]] == c]
        tri = np.flatnonzero(np.isin(F, e.ravel()).sum(axis=1) >= 2)
        names = sorted({surface.patch_names[int(p)] for p in patch[tri]}) or ["?"]
        out.append((int(sizes[c]), "/".join(names), V[int(e[0, 0])]))
    return out


def _welded(surface: Surface, report: dict, tol: Tolerances) -> Surface:
    """The surface with the vertices that coincide on the snap grid merged, when the checks (taken on
    the merged vertices) found it a manifold with no pinch there: two copies of one point come from a
    face whose loops touch at a point (a courtyard touching a taller part's corner at roof level),
    which the union keeps as two vertices; left apart, the domain's closing and the volume meshers
    would see edges used once along them. Otherwise (or with nothing to merge) the surface as it is."""
    from cityseam.surface.assembling import compact
    from cityseam.surface.checks import merge_coincident

    if report.get("pinched_vertices"):
        return surface
    merged = merge_coincident(surface.vertices, surface.faces, tol.precision)
    if merged is None:
        return surface
    F, _, _, keep = merged
    V, F = compact(surface.vertices, F)
    report["vertices"], report["triangles"] = int(len(V)), int(len(F))
    report["welded_vertices"] = int(len(surface.vertices) - len(V))
    return Surface(vertices=V, faces=F, patch=np.asarray(surface.patch)[keep], patch_names=surface.patch_names)


def _landcover_regions(landcover, buildings, prepared, excluded, boundary, near, thr, tol) -> tuple:
    """The land-cover classes' regions (:func:`cityseam.landcover.class_regions`, snap = [landcover]
    snap or 0.25 near_edge) and the buildings with the regions' vertices on their outlines inserted
    (:func:`cityseam.landcover.imprint.split_outlines`), prepared again: (buildings, prepared,
    excluded, gaps, hair, regions, the report's "landcover" section so far)."""
    from cityseam.landcover import class_regions
    from cityseam.landcover.imprint import split_outlines

    snap = landcover.snap or 0.25 * near
    fps = [prepared[k][2] for k, b in enumerate(buildings) if b.bid not in excluded]
    regions = class_regions(landcover, boundary, fps, snap, tol.precision)
    buildings, n_ins = split_outlines(buildings, regions, 2 * tol.precision)
    if n_ins:
        prepared = prepare(buildings, tol, thr)
    excluded, gaps, hair = exclusions(buildings, prepared, tol, near)
    rep = landcover.summary()
    rep.update(snap_m=snap, outline_vertices_inserted=n_ins,
               areas_m2={c.patch: float(r.area) for c, r in regions})
    return buildings, prepared, excluded, gaps, hair, regions, rep


def _class_qt(surface: Surface, q: np.ndarray, patches: dict) -> dict:
    """Qt statistics (mean, min, below 0.1 and 0.3) of the terrain and each class patch."""
    out = {}
    P = np.asarray(surface.patch)
    for name, pid in [("terrain", 0)] + sorted(patches.items(), key=lambda kv: kv[1]):
        qq = q[P == pid]
        out[name] = {"triangles": int(len(qq)), "mean": float(qq.mean()) if len(qq) else None,
                     "min": float(qq.min()) if len(qq) else None, "below_0.1": int((qq < 0.1).sum()),
                     "below_0.3": int((qq < 0.3).sum())}
    return out


class _LaterCurves:
    """The curves left to discretise (idx: those of no terrain loop), discretised when called:
    once, when the faces' mesher inputs are prepared (:func:`mesh_domains`' before_faces), while
    the terrain is meshed; returns the sizes of the points it added. Their ends are points of X,
    whose sizes h_known holds; the time goes to timings["discretise"]."""

    def __init__(self, curves, X, points, ground, size, h_known, idx, timings):
        self.curves, self.X, self.points, self.ground, self.size = curves, X, points, ground, size
        self.h_known, self.timings = h_known, timings
        self.pending = [idx]  # emptied once they are discretised

    def __call__(self) -> np.ndarray:
        t1 = time.perf_counter()
        _, h_new = discretise(self.curves, self.X, self.points, self.ground, self.size, self.h_known[:len(self.X)],
                              idx=self.pending.pop())
        self.timings["discretise"] += time.perf_counter() - t1
        return h_new


def _discretise_terrain_first(curves, X, site, ground, size, timings) -> tuple[np.ndarray, _LaterCurves]:
    """The terrain's curves discretised (those of every terrain domain: the land-cover classes' too,
    whose edges along a building are seams no longer in the default terrain's loops; the terrain
    domains are prepared for the mesher before the faces' curves are discretised): its mesh (the
    largest domain) starts while the faces' other curves are discretised and their inputs prepared
    (mesh_domains); the curves come out the same.
    Returns (the size field at X's points and then at the points added, the other curves)."""
    in_terrain = np.zeros(len(curves), dtype=bool)
    for dom in site.domains:  # the terrain and its land-cover class domains, prepared together
        if dom.kind == "terrain":
            in_terrain[curves_of(dom)] = True
    h_known = np.concatenate(discretise(curves, X, site.points, ground, size, idx=np.flatnonzero(in_terrain)))
    return h_known, _LaterCurves(curves, X, site.points, ground, size, h_known, np.flatnonzero(~in_terrain), timings)


def _mesh_rounds(site, curves, size, h_known, later_curves, grading, optsteps, ground, progress, cancel, stats, notes,
                 triangulator, tol) -> set[int]:
    """Every domain meshed, then (up to two more rounds) the faces whose curves got points from a
    mesh on their other side and whose meshes lack them re-meshed. Returns the curves that got
    points from the meshes (harvest)."""
    domains, P = site.domains, site.points
    todo = list(range(len(domains)))
    changed: set[int] = set()  # the curves that got points from the meshes (harvest)
    for rnd in range(3):
        if not todo:
            break
        X = P.array()
        mesh_domains(domains, todo, curves, X, size, h_known, grading, optsteps, ground, progress, cancel, stats,
                     notes, triangulator, before_faces=later_curves if later_curves.pending else None, points=P,
                     tables=site.tables, patch_names=site.patch_names)
        inserted = harvest(domains, todo, curves, P, ground, tol)
        changed.update(inserted)
        stats["inserted_boundary_points"] += sum(inserted.values())
        if rnd == 2 or not inserted:
            break
        todo = [d for d, dom in enumerate(domains) if dom.kind == "face" and
                any(ci in inserted for loop in dom.loops for ci, _ in loop) and misses(dom, curves)]
        stats["remeshed_faces"] += len(todo)
    return changed


def _assemble_and_check(site, curves, ground, stats, changed, tol, timings) -> tuple:
    """The domains' meshes in one surface, oriented, compacted and free of T-junctions, and its
    checks: (surface, the report of check_surface with "terrain_fit", the triangles' Qt (m,), the
    Qt statistics). The self-intersection check runs on a thread meanwhile."""
    from .quality import qt_statistics

    domains, tables = site.domains, site.tables
    t0 = time.perf_counter()
    V, F, Pt, counts = assemble(domains, curves, site.points.array(), ground, stats, changed, tables)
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
        surface = Surface(vertices=V, faces=F, patch=Pt, patch_names=site.patch_names)
        timings["assemble"] = time.perf_counter() - t0

        t0 = time.perf_counter()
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
    return surface, report, q, qt
