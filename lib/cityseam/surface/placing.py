"""Placing the buildings on the ground (step 1 of :mod:`cityseam.surface.build`).

Each building's polyhedra are prepared (short edges collapsed, bottom faces found, the footprint
made), buildings that cannot be stitched are left out (touching footprints, fins and slots in an
outline, gaps too narrow to mesh), the ground reference z0 under each footprint is taken and lifted
where a wall would not reach its top or a floating face would come too close to the ground.

Shapes: xy (n,2), points (n,3) float64 in the local frame (m); faces (m,3) int64.
"""
from __future__ import annotations

import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import chain

import numpy as np

from cityseam.core.geometry import face_normal, face_normals, plane_bases, ring_table
from cityseam.core.model import Building, CitySeamError, Polyhedron
from cityseam.core.tolerances import Tolerances
from cityseam.surface.curves import Edges, Points, runs
from cityseam.surface.meshing import Domain


def patch_word(bid: str) -> str:
    """'building_<bid>' as an OpenFOAM word (letters, digits, underscores)."""
    w = re.sub(r"[^A-Za-z0-9_]", "_", str(bid))
    return f"building_{w}"


def ccw_boundary(boundary: np.ndarray) -> np.ndarray:
    """The terrain's outer edge as a (k,2) float polygon, counter-clockwise (reversed if it was
    not); CitySeamError with fewer than 3 vertices."""
    boundary = np.asarray(boundary, dtype=float).reshape(-1, 2)
    if len(boundary) < 3:
        raise CitySeamError("terrain boundary: needs at least 3 vertices")
    from cityseam.core.geometry import ring_area
    if ring_area(boundary) <= 0:
        boundary = boundary[::-1]
    return boundary


def exclusions(buildings: list[Building], prepared: list, tol: Tolerances, near: float) -> tuple[dict, list, float]:
    """The buildings that cannot be stitched, {building id: reason} (touching footprints, fins and
    slots in an outline, gaps narrower than ``hair``), the hairline gaps between the others' footprints
    (each with how it was treated), and hair = max(min_edge, 0.02 near_edge) (m). prepared: of
    :func:`prepare`."""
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
    return excluded, gaps, hair


@dataclass
class Placement:
    """The buildings placed on the ground and the terrain around them.

    points: the global vertex table so far (bottom vertices on the ground, the others at z0, then
    the terrain boundary's); edges: every loop's edges, which become the curves; domains: the
    terrain (first; its loops: the boundary, then the seams) and every building face, whose loops
    are lists of edge ranges until :meth:`Edges.to_curves`; patch_names: "terrain", then one per
    building; lifted: [{"building", "lift_m"}]; building_info: [{"building", "patch", "z0"}];
    face_edges: each face domain's edges (first, end), in the domains' order; tables: the domains'
    frames "origin", "u", "v", "normal", (D,3) each (zeros for the terrain)."""

    points: Points
    edges: Edges
    domains: list
    patch_names: list
    lifted: list
    building_info: list
    face_edges: list
    tables: dict


def place_buildings(buildings: list[Building], prepared: list, excluded: dict, ground, boundary: np.ndarray,
                    how: str, res: float, near: float, hmax: float, tol: Tolerances, notes: list,
                    check_cancel) -> Placement:
    """Place every building not ``excluded`` on the ground (z0 = its ground reference ``how``,
    sampled about every max(res / 2, near) m, raised by :func:`needed_lifts`) and make the domains:
    one per side face of each, then the terrain inside ``boundary`` (the (k,2) CCW outer edge). Notes
    on skipped faces and on bottom loops other than the given outlines go to ``notes``. Raises
    CitySeamError when a footprint is not inside the boundary."""
    import shapely

    bpoly = shapely.Polygon(boundary)
    P = Points()
    edges = Edges()  # every loop's edges; they become the curves when the placement is done
    ground_vid: dict[tuple[int, int], int] = {}  # snapped (x, y) of bottom vertices -> global id
    domains: list[Domain] = []
    patch_names = ["terrain"]
    used_names = {"terrain"}
    lifted = []
    building_info = []
    on_ground = []  # the bottom vertices' (k,3) rows in P, whose z the ground gives
    placed = [k for k, b in enumerate(buildings) if b.bid not in excluded]
    z0 = ground_references([prepared[k][2] for k in placed], ground, how, max(res / 2.0, near)) if placed else []
    lift = needed_lifts([prepared[k][0] for k in placed], z0, ground, res, max(0.25 * near, 10 * tol.min_edge), tol)
    z0s, lifts = dict(zip(placed, np.asarray(z0).tolist())), dict(zip(placed, lift.tolist()))
    frames = _face_frames([prepared[k][0] for k in placed])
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
        for poly, V, is_bottom, normals in per_poly:
            seam_ab, rest, skipped = _place_polyhedron(poly, V, is_bottom, normals, z0, patch_id, P, ground_vid,
                                                       on_ground, frames, tol)
            notes += [f"building {b.bid}: a face without area was skipped"] * skipped
            later.append((seam_ab, rest))
        n_given = len(b.bottom_outlines)
        n_found = sum(len(lp) for lp in bottoms)
        if n_given and n_given != n_found:
            notes.append(f"building {b.bid}: {n_found} bottom loop(s) in the polyhedra, "
                         f"{n_given} bottom outline loop(s) given")
    seams, face_edges, tables = _face_domains(later, edges, domains, hmax)
    del later
    if on_ground:  # the bottom vertices' heights, in one call (P holds these arrays)
        z = ground.sample(np.concatenate([xyz[:, :2] for xyz in on_ground]))
        for xyz, zk in zip(on_ground, np.split(z, np.cumsum([len(xyz) for xyz in on_ground])[:-1])):
            xyz[:, 2] = zk
    # terrain boundary: vertices kept, curves on the ground
    bids = P.add(np.c_[boundary, ground.sample(boundary)])
    bids = bids.tolist()
    terrain_loop = [edges.add(bids, bids[1:] + bids[:1], True)]
    domains.insert(0, Domain(kind="terrain", patch=0, loops=[terrain_loop, seams], maxh=hmax))
    return Placement(P, edges, domains, patch_names, lifted, building_info, face_edges, tables)


def _place_polyhedron(poly, V, is_bottom, normals, z0, patch_id, P: Points, ground_vid: dict, on_ground: list, frames,
                      tol: Tolerances) -> tuple:
    """One polyhedron of :func:`prepare` (poly, its vertices V (n,3), is_bottom per face, the
    faces' normals (f,3)) at height z0: its vertices get global ids in P (bottom vertices merged by
    snapped xy through ground_vid, shared with the terrain, their (k,3) rows added to on_ground for
    their heights from the ground; the others at V + z0). Returns (its seam edges (a, b): the
    bottom faces' outer edges, the terrain on their left, (gid, faces, patch_id, normals, us, vs,
    origins) of its side faces with an area or None, the number of side faces without one); frames:
    :func:`_face_frames`, advanced by one."""
    q = tol.precision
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
    if not faces:
        return seam_ab, None, skipped
    origins = V[[poly.faces[f][0][0] for f in faces]] + np.array([0, 0, z0])
    return seam_ab, (gid, [poly.faces[f] for f in faces], patch_id, normals[faces], us, vs, origins), skipped


def _face_domains(later: list, edges: Edges, domains: list, hmax: float) -> tuple[list, list, dict]:
    """Every polyhedron's seam edges, then its faces' loops and domains (appended to ``domains``),
    in the placement's order (which numbers the curves); later: per polyhedron (seam edges (a, b),
    its faces of :func:`_place_polyhedron` or None). Returns (the seams: the terrain's inner loops,
    each face domain's edges (first, end), the frames' tables of :class:`Placement`)."""
    seams: list[range] = []  # terrain loops: edges with the terrain on the left
    # the faces' loops of all polyhedra in one call
    loops_of = iter(_face_loops([rest[:2] for _, rest in later if rest is not None]))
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
    frames = np.concatenate(frame_rows, dtype=float)
    tables = {a: np.ascontiguousarray(frames[:, k]) for k, a in enumerate(("origin", "u", "v", "normal"))}
    return seams, face_edges, tables


def _footprint_polygons(buildings: list[Building], bottoms: list[list[list[np.ndarray]]]) -> list:
    """Each building's ground footprint as a shapely geometry: the valid union of its bottom faces
    (bottoms[k]: per face, its 3D loops, outer first), else the hull of its vertices. The same
    GEOS calls per building as one at a time, made for all buildings at once."""
    import shapely

    coords, ring_of, poly_of, bld_of = [], [], [], []
    n_rings = n_polys = 0
    for k, faces in enumerate(bottoms):
        for loops in faces:
            for loop in loops:
                coords.append(np.asarray(loop)[:, :2])
                ring_of.append(np.full(len(loop), n_rings))
                poly_of.append(n_polys)
                n_rings += 1
            bld_of.append(k)
            n_polys += 1
    out = [None] * len(buildings)
    if n_polys:
        rings = shapely.linearrings(np.concatenate(coords), indices=np.concatenate(ring_of))
        polys = shapely.polygons(rings, indices=np.array(poly_of))
        bld_of = np.array(bld_of)
        count = np.bincount(bld_of, minlength=len(buildings))
        grid = np.full((len(buildings), int(count.max())), None, dtype=object)  # one row per building
        col = np.arange(n_polys) - (np.cumsum(count) - count)[bld_of]
        grid[bld_of, col] = polys
        has = np.flatnonzero(count)
        for k, geom in zip(has.tolist(), shapely.make_valid(shapely.union_all(grid[has], axis=1)).tolist()):
            out[k] = geom
    for k in np.flatnonzero([g is None for g in out]).tolist():
        pts = np.concatenate([p.vertices[:, :2] for p in buildings[k].polyhedra])
        out[k] = shapely.MultiPoint(pts).convex_hull
    return out


def ground_reference(geom, ground, how: str, spacing: float) -> float:
    """Reference ground height (m) under a footprint: "min" | "mean" | "max" | "centroid".

    Samples the footprint's boundary every spacing/4 and a grid of interior points ``spacing`` (m) apart.
    """
    return float(ground_references([geom], ground, how, spacing)[0])


def ground_references(geoms: list, ground, how: str, spacing: float) -> np.ndarray:
    """:func:`ground_reference` of many footprints (n,): the same values, with one ground sample
    and one point-in-polygon call for all of them."""
    import shapely

    from cityseam.ingest.dem import FlatGround

    if isinstance(ground, FlatGround):  # one height everywhere
        return np.full(len(geoms), float(ground.elevation))
    if how == "centroid":
        xy = []
        for geom in geoms:
            c = geom.centroid
            if not geom.covers(c):
                c = geom.representative_point()
            xy.append([c.x, c.y])
        return ground.sample(np.array(xy).reshape(-1, 2))
    geoms = np.array(geoms, dtype=object)
    bounds = shapely.bounds(geoms)
    spacing = np.maximum(np.maximum(spacing, np.max(bounds[:, 2:] - bounds[:, :2], axis=1) / 200.0), 1e-3)
    # the boundaries, every spacing/4
    line = np.flatnonzero(shapely.get_type_id(geoms) != shapely.GeometryType.POINT)
    b_xy, b_of = shapely.get_coordinates(shapely.segmentize(shapely.boundary(geoms[line]), spacing[line] / 4),
                                         return_index=True)
    b_of = line[b_of]
    # a grid of interior points, spacing apart
    grid, g_of = [], []
    for k, ((xmin, ymin, xmax, ymax), h) in enumerate(zip(bounds.tolist(), spacing.tolist())):
        gx = np.arange(xmin + h / 2, xmax, h)
        gy = np.arange(ymin + h / 2, ymax, h)
        if len(gx) and len(gy):
            X, Y = np.meshgrid(gx, gy)
            grid.append(np.stack([X.ravel(), Y.ravel()], axis=1))
            g_of.append(np.full(grid[-1].shape[0], k))
    if grid:
        grid, g_of = np.concatenate(grid), np.concatenate(g_of)
        shapely.prepare(geoms)
        inside = shapely.contains_xy(geoms[g_of], grid[:, 0], grid[:, 1])
        grid, g_of = grid[inside], g_of[inside]
    else:
        grid, g_of = np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    # each footprint's heights: its boundary's, then its grid's (both grouped by footprint), or
    # its centroid's when it has no point
    # (all at once: the samples sorted by footprint, boundary ones first, then reduced per footprint)
    z = np.concatenate([ground.sample(b_xy), ground.sample(grid)])
    of = np.concatenate([b_of, g_of]).astype(np.int64)
    order = np.argsort(of, kind="stable")
    z, of = z[order], of[order]
    count = np.bincount(of, minlength=len(geoms))
    out = np.zeros(len(geoms))
    has = np.flatnonzero(count)
    if len(has):
        at = np.searchsorted(of, has)
        if how == "mean":
            out[has] = np.add.reduceat(z, at) / count[has]
        else:
            out[has] = (np.minimum if how == "min" else np.maximum).reduceat(z, at)
    for k in np.flatnonzero(count == 0).tolist():  # no sample inside: its centroid's height
        c = geoms[k].centroid
        out[k] = float(ground.sample(np.array([[c.x, c.y]]))[0])
    return out


def collapse_short_edges(poly: Polyhedron, thr: float) -> tuple[Polyhedron, int]:
    """Remove walls narrower and steps lower than ``thr`` (m) from a prism-union polyhedron.

    Vertex columns (same xy) closer than thr are merged, and z levels closer than thr are
    merged (the higher moves down); loops lose repeats and back-and-forth spikes, faces that
    collapse vanish and faces squeezed onto each other (a closed slot or fin) cancel out.
    Such slivers (a few mm, from input noise or union intersections) otherwise force needle
    triangles. Columns whose merge would make an edge of more than two faces (a pinch) are kept
    apart. Returns (polyhedron, number of merged columns + levels).
    """
    from scipy.spatial import cKDTree

    V = np.asarray(poly.vertices, float).copy()
    zs = np.unique(V[:, 2])
    n_merged = 0
    # z levels
    if len(zs) > 1:
        level = zs.copy()
        for i in range(1, len(zs)):
            if zs[i] - level[i - 1] < thr:
                level[i] = level[i - 1]
                n_merged += 1
        V[:, 2] = level[np.searchsorted(zs, V[:, 2])]
    # xy columns closer than thr, merged unless that pinches a loop
    cols = np.unique(V[:, :2], axis=0, return_inverse=True)
    xy, col = cols[0], cols[1].reshape(-1)
    pairs = sorted(cKDTree(xy).query_pairs(thr))
    blocked = np.zeros(len(xy), dtype=bool)
    for _ in range(8):
        rep, n_cols = _merge_columns(len(xy), pairs, blocked)
        if n_merged + n_cols == 0:
            return poly, 0
        W = V.copy()
        W[:, :2] = xy[rep[col]]
        uniq, inv = np.unique(W, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        faces, pinched = _collapsed_faces(poly, uniq, inv)
        if not pinched:
            break
        # a merge made an edge of four faces (two crossings a few mm apart with building between
        # them become one column: a vertical edge of four walls): keep those columns apart
        vert_rep = np.zeros(len(uniq), dtype=np.int64)
        vert_rep[inv] = rep[col]
        block = np.isin(rep, vert_rep[sorted(pinched)]) & (np.bincount(rep, minlength=len(xy))[rep] > 1)
        if not np.any(block & ~blocked):
            break  # the pinch was in the input, not made by a merge
        blocked |= block
    n_merged += n_cols
    # the vertices no face uses any more (of collapsed faces) dropped: they would be surface
    # vertices no triangle has
    used = np.zeros(len(uniq), dtype=bool)
    for face in faces:
        for loop in face:
            used[np.asarray(loop, dtype=np.int64)] = True
    if not used.all():
        remap = np.cumsum(used) - 1
        uniq = uniq[used]
        faces = [[remap[np.asarray(loop, dtype=np.int64)] for loop in face] for face in faces]
    return Polyhedron(vertices=uniq, faces=faces), n_merged


def _merge_columns(n: int, pairs: list, blocked: np.ndarray) -> tuple[np.ndarray, int]:
    """Union-find over n columns joined by pairs (blocked columns stay alone): (representative
    per column (n,), number of merges)."""
    parent = np.arange(n)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    merges = 0
    for ca, cb in pairs:
        if blocked[ca] or blocked[cb]:
            continue
        ra, rb = find(ca), find(cb)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
            merges += 1
    return np.array([find(c) for c in range(n)], dtype=np.int64), merges


def _collapsed_faces(poly: Polyhedron, uniq: np.ndarray, inv: np.ndarray) -> tuple[list, set]:
    """poly's faces renumbered by inv (vertex -> merged vertex): loops get the merged vertices that
    now lie inside their edges (see :func:`_vertices_on_edges`), lose repeats and back-and-forth
    spikes (a, b, a), faces whose outer loop collapses vanish, faces squeezed onto each other cancel
    out. Returns (faces, ends of edges that more than two faces share: pinches)."""
    faces, pinched = [], set()
    renumbered = [[inv[np.asarray(loop)] for loop in face] for face in poly.faces]
    on_edge = _vertices_on_edges(renumbered, uniq)
    for face in renumbered:
        loops = []
        for k, loop in enumerate(face):
            g = _with_edge_vertices(loop, on_edge)
            changed = True
            while changed and len(g) >= 3:  # drop repeats and back-and-forth spikes (a, b, a)
                changed = False
                for i in range(len(g)):
                    if g[i] == g[i - 1]:
                        del g[i]
                        changed = True
                        break
                    if len(g) >= 3 and g[i - 2] == g[i]:
                        del g[i - 1]
                        changed = True
                        break
            g = np.asarray(g, dtype=np.int64)
            if len(g) >= 3:
                loops.append(g.astype(np.int64))
            elif k == 0:
                break  # the outer loop collapsed: the face vanished
        else:
            if loops and np.linalg.norm(face_normal(uniq[loops[0]])) > 0.5:
                faces.append(loops)
    # faces squeezed onto each other (the two sides of a collapsed slot or fin) cancel out
    keys = {}
    for i, f in enumerate(faces):
        if len(f) == 1:
            keys.setdefault(tuple(sorted(f[0].tolist())), []).append(i)
    drop = set()
    for idx in keys.values():
        if len(idx) == 2:
            a, b = faces[idx[0]][0], faces[idx[1]][0]
            na, nb = face_normal(uniq[a]), face_normal(uniq[b])
            if float(np.dot(na, nb)) < -0.99:
                drop.update(idx)
    faces = [f for i, f in enumerate(faces) if i not in drop]
    # an edge of more than two faces: its ends are pinches
    if faces:
        e = np.concatenate([np.c_[lp, np.roll(lp, -1)] for f in faces for lp in f])
        e.sort(axis=1)
        key, cnt = np.unique(e[:, 0] * len(uniq) + e[:, 1], return_counts=True)
        over = key[cnt > 2]
        pinched = set((over // len(uniq)).tolist()) | set((over % len(uniq)).tolist())
    return faces, pinched


def _vertices_on_edges(faces: list, uniq: np.ndarray, eps: float = 1e-6) -> dict:
    """The merged vertices (of any loop) that lie inside an edge of the loops (within eps m of it,
    not at its ends): {(a, b): [vertices, in order from a to b]}, for both directions of the edge.

    A merge moves vertices by up to thr: a z level merged down puts the top of a 1 cm step on the
    roof edge beside it, and the step's wall then runs out along that edge and back (a, b, c with c
    between a and b, not a repeat that the spike removal sees); the face beyond the edge is left
    with one long edge where the other side now has two. Splitting every edge at the vertices on it
    turns such a fold into a spike (a, b, a) and keeps the faces on both sides of an edge meeting
    vertex for vertex (the CDT rejects a loop that runs back over itself)."""
    from scipy.spatial import cKDTree

    loops = [loop for face in faces for loop in face if len(loop) >= 2]
    if not loops:
        return {}
    a = np.concatenate(loops)
    b = np.concatenate([np.roll(loop, -1) for loop in loops])
    keep = a != b
    a, b = a[keep], b[keep]
    used = np.unique(a)
    P = uniq[used]
    tree = cKDTree(P)
    A, B = uniq[a], uniq[b]
    mid, half = 0.5 * (A + B), 0.5 * np.linalg.norm(B - A, axis=1)
    out = {}
    for e, near in enumerate(tree.query_ball_point(mid, half + eps)):
        if len(near) <= 2:
            continue  # only its own ends
        d = B[e] - A[e]
        L2 = float(d @ d)
        c = used[np.asarray(near)]
        c = c[(c != a[e]) & (c != b[e])]
        t = (uniq[c] - A[e]) @ d / L2
        off = np.linalg.norm(uniq[c] - (A[e] + t[:, None] * d), axis=1)
        inside = (off <= eps) & (t * np.sqrt(L2) > eps) & ((1 - t) * np.sqrt(L2) > eps)
        if inside.any():
            order = np.argsort(t[inside])
            out[(int(a[e]), int(b[e]))] = c[inside][order].tolist()
            out[(int(b[e]), int(a[e]))] = c[inside][order[::-1]].tolist()
    return out


def _with_edge_vertices(loop: np.ndarray, on_edge: dict) -> list:
    """The loop (vertex ids) as a list, with the vertices on_edge holds for its edges inserted."""
    g = loop.tolist()
    if not on_edge:
        return g
    out = []
    for i, v in enumerate(g):
        out.append(v)
        out.extend(on_edge.get((v, g[(i + 1) % len(g)]), ()))
    return out


def _may_collapse(polys: list[Polyhedron], thr: float) -> np.ndarray:
    """Per polyhedron (bool): collapse_short_edges may merge something, i.e. two z levels or two
    vertex columns come within thr (with a margin over rounding); one search for all of them."""
    from scipy.spatial import cKDTree

    r = thr * (1 + 1e-9) + 1e-12
    out = np.zeros(len(polys), dtype=bool)
    if polys:
        V = np.concatenate([np.asarray(poly.vertices, float) for poly in polys])
        of = np.repeat(np.arange(len(polys)), [len(poly.vertices) for poly in polys])
        # two distinct z levels of a polyhedron closer than r: its heights sorted, neighbours compared
        o = np.lexsort((V[:, 2], of))
        z, oz = V[o, 2], of[o]
        dz = np.diff(z)
        out[oz[1:][(oz[1:] == oz[:-1]) & (dz > 0) & (dz < r)]] = True
        i, j = cKDTree(V[:, :2]).query_pairs(r, output_type="ndarray").T
        distinct = (of[i] == of[j]) & np.any(V[i, :2] != V[j, :2], axis=1)
        out[of[i[distinct]]] = True
    return out


def prepare(buildings: list[Building], tol: Tolerances, thr: float = 0.0) -> list:
    """Per building: (per polyhedron (poly, vertices, is_bottom per face, normals of the outer
    loops (f,3)), bottom faces as 3D loops, footprint, merged). Short edges are collapsed first
    (thr > 0); the normals of all faces are computed together."""
    polys, merged = [], []
    short = _may_collapse([poly for b in buildings for poly in b.polyhedra], thr) if thr > 0 else []
    for b in buildings:
        merged.append(0)
        for poly in b.polyhedra:
            if thr > 0 and short[len(polys)]:
                poly, m = collapse_short_edges(poly, thr)
                merged[-1] += m
            polys.append((poly, np.asarray(poly.vertices, float)))
    # every loop of every face of every polyhedron in one flat index array into all vertices
    faces = [face for poly, _ in polys for face in poly.faces]
    loops = list(chain.from_iterable(faces))
    loop_len = np.fromiter(map(len, loops), dtype=np.int64, count=len(loops))
    face_nl = np.fromiter(map(len, faces), dtype=np.int64, count=len(faces))
    poly_nf = [len(poly.faces) for poly, _ in polys]
    offset = np.cumsum([0] + [len(V) for _, V in polys])[:-1].astype(np.int64)
    face_of_loop = np.repeat(np.arange(len(faces)), face_nl)
    idx = np.concatenate(loops + [np.zeros(0, dtype=np.int64)], dtype=np.int64, casting="same_kind")
    idx += np.repeat(np.repeat(offset, poly_nf)[face_of_loop], loop_len)
    V_all = np.concatenate([V for _, V in polys]) if polys else np.zeros((0, 3))
    at = np.cumsum(loop_len) - loop_len
    first = np.cumsum(face_nl) - face_nl  # each face's outer loop
    j = first[face_nl > 0]
    normals = face_normals(V_all, (idx[runs(at[j], loop_len[j])], loop_len[j]))
    # bottom faces: all their vertices at z = 0, looking down
    above = ~(np.abs(V_all[idx, 2]) <= tol.precision)
    n_above = np.bincount(np.repeat(face_of_loop, loop_len), above, minlength=len(faces))
    bottom = (n_above == 0) & (normals[:, 2] < -0.5)
    out, k, f = [], 0, 0
    for b, m in zip(buildings, merged):
        per_poly, bottoms = [], []
        for poly, V in polys[k:k + len(b.polyhedra)]:
            nf = normals[f:f + len(poly.faces)]
            is_bottom = bottom[f:f + len(poly.faces)].tolist()
            for i in np.flatnonzero(bottom[f:f + len(poly.faces)]).tolist():
                j = first[f + i]
                bottoms.append([V_all[idx[at[j + r]:at[j + r] + loop_len[j + r]]] for r in range(face_nl[f + i])])
            f += len(poly.faces)
            per_poly.append((poly, V, is_bottom, nf))
        k += len(b.polyhedra)
        out.append((per_poly, bottoms, m))
    geoms = _footprint_polygons(buildings, [bottoms for _, bottoms, _ in out])
    return [(per_poly, bottoms, geom, m) for (per_poly, bottoms, m), geom in zip(out, geoms)]


def touching(buildings, prepared, tol: Tolerances) -> dict[str, str]:
    """Buildings whose ground footprints share more than a point with another building's.

    Separate buildings must not touch (touching prisms are one cluster, united); when a union
    failed, the runner keeps the members as separate touching solids, which cannot be stitched
    into one manifold surface. Greedily keeps the largest of each touching group and returns
    {excluded building id: reason}.
    """
    import shapely

    geoms = [p[2] if p[1] else None for p in prepared]
    idx = [i for i, g in enumerate(geoms) if g is not None and not g.is_empty]
    if len(idx) < 2:
        return {}
    tree = shapely.STRtree([geoms[i] for i in idx])
    pairs = tree.query([geoms[i] for i in idx], predicate="intersects")
    touch: dict[int, set] = {}
    for a, b in zip(*pairs):
        if a >= b:
            continue
        ia, ib = idx[a], idx[b]
        inter = geoms[ia].intersection(geoms[ib])
        if inter.area > 0 or inter.length > tol.min_edge:
            touch.setdefault(ia, set()).add(ib)
            touch.setdefault(ib, set()).add(ia)
    out: dict[str, str] = {}
    kept: set[int] = set()
    for i in sorted(touch, key=lambda i: -geoms[i].area):
        hit = touch[i] & kept
        if hit:
            other = buildings[min(hit)].bid
            out[buildings[i].bid] = (f"its footprint touches or overlaps building {other} (their union failed); "
                                     f"left out of the seamless surface")
        else:
            kept.add(i)
    return out


def slivers(buildings, prepared, excluded, width: float) -> dict[str, str]:
    """Buildings whose ground outline has a fin or slot narrower than ``width`` (m).

    Two outline edges that share no vertex but come closer than ``width`` (typically a sliver
    left by uniting nearly-collinear footprints) leave a terrain strip (or a wall fin) no mesher
    can fill. Returns {building id: reason naming the place}.
    """
    import shapely

    rings = [(i, loop) for i, (b, p) in enumerate(zip(buildings, prepared)) if b.bid not in excluded
             for loops in p[1] for loop in loops]
    if not rings:
        return {}
    # every outline edge (its start, its end: the next vertex of its ring) and its building
    xy, ring, _, nxt, _ = ring_table([np.asarray(loop)[:, :2] for _, loop in rings])
    S = np.stack([xy, xy[nxt]], axis=1)
    own = np.array([i for i, _ in rings], dtype=np.int64)[ring]
    lines = shapely.linestrings(S)
    tree = shapely.STRtree(lines)
    # candidates: the edges whose boxes come within width (a little more: every pair dwithin is
    # one), of one building and sharing no end; then GEOS' dwithin on those alone (most boxes that
    # meet are of neighbouring edges of a ring, whose distance is 0)
    lo, hi = S.min(axis=1), S.max(axis=1)
    pad = width * (1 + 1e-9) + 1e-12
    i, j = tree.query(shapely.box(lo[:, 0] - pad, lo[:, 1] - pad, hi[:, 0] + pad, hi[:, 1] + pad))
    k = (i < j) & (own[i] == own[j])
    i, j = i[k], j[k]
    adjacent = np.all(S[i][:, :, None, :] == S[j][:, None, :, :], axis=-1).any(axis=(1, 2))  # a shared end
    i, j = i[~adjacent], j[~adjacent]
    k = shapely.dwithin(lines[i], lines[j], width)
    i, j = i[k], j[k]
    o = np.lexsort((j, i))
    i, j = i[o], j[o]
    _, first = np.unique(own[i], return_index=True)  # the first such pair of each building
    out: dict[str, str] = {}
    for k in np.sort(first).tolist():
        x, y = (0.25 * (S[i[k]][0] + S[i[k]][1] + S[j[k]][0] + S[j[k]][1])).tolist()
        out[buildings[own[i[k]]].bid] = (f"its ground outline has a fin or slot narrower than {width} m near "
                                         f"({x:.3f}, {y:.3f}) (local frame); left out of the seamless surface")
    return out


def hairline_gaps(buildings, prepared, excluded, width: float) -> list[dict]:
    """Pairs of buildings whose footprints are closer than ``width`` (m) without touching.

    The terrain strip between them can only be meshed with sliver triangles; these pairs are
    reported (the footprint clustering should snap them together).
    """
    import shapely

    idx = [i for i, p in enumerate(prepared) if p[1] and buildings[i].bid not in excluded]
    if len(idx) < 2:
        return []
    geoms = [prepared[i][2] for i in idx]
    tree = shapely.STRtree(geoms)
    a, b = tree.query(geoms, predicate="dwithin", distance=width)
    o = np.lexsort((b, a))  # in the buildings' order
    out = []
    for i, j in zip(a[o].tolist(), b[o].tolist()):
        if i < j:
            d = float(geoms[i].distance(geoms[j]))
            if d > 0:
                c = shapely.get_coordinates(shapely.shortest_line(geoms[i], geoms[j])).mean(axis=0)
                out.append({"buildings": [buildings[idx[i]].bid, buildings[idx[j]].bid], "gap_m": round(d, 4),
                            "at_local_xy": [round(float(c[0]), 3), round(float(c[1]), 3)]})
    return out


def needed_lifts(per_polys, z0s, ground, res, clear, tol: Tolerances) -> np.ndarray:
    """Metres to raise each building (per_poly of :func:`prepare`, ground reference z0) so no
    wall's bottom (on the ground) reaches the wall's top and no floating downward face is closer
    than ``clear`` to the ground below it (n,). The side faces of all buildings are taken as one
    table, and the ground is sampled once for all of them. On flat ground a building at the
    ground's elevation can need a lift only if one of its vertices off the ground is lower than
    ``clear`` (a low wall, a low floating face): only those buildings are looked at."""
    from cityseam.ingest.dem import FlatGround

    if isinstance(ground, FlatGround) and len(z0s):
        def lowest_off_ground(per_poly):  # of the building's vertices not on the ground
            z = np.concatenate([V[:, 2] for _, V, _, _ in per_poly] + [np.zeros(0)])
            z = z[np.abs(z) > tol.precision]
            return float(z.min()) if len(z) else np.inf

        e = float(ground.elevation)
        look = [k for k, (per_poly, z0) in enumerate(zip(per_polys, z0s))
                if float(z0) != e or lowest_off_ground(per_poly) <= clear + 1e-6]
        if len(look) < len(z0s):
            lift = np.zeros(len(z0s))
            if look:
                lift[look] = needed_lifts([per_polys[k] for k in look], [z0s[k] for k in look], ground, res, clear,
                                           tol)
            return lift
    lift = np.zeros(len(z0s))
    Vs, v_parts, f_parts, outer, floating = [], [], [], [], []
    face_bld, face_z0, n_v, n_f = [], [], 0, 0
    for k, (per_poly, z0) in enumerate(zip(per_polys, z0s)):
        for poly, V, is_bottom, normals in per_poly:
            faces = [f for f, bot in enumerate(is_bottom) if not bot]
            if not faces:
                continue
            Vs.append(V)
            loops = [np.asarray(loop) for f in faces for loop in poly.faces[f]]
            v_parts.append(np.concatenate(loops) + n_v)
            f_parts.append(np.repeat(np.repeat(np.arange(n_f, n_f + len(faces)), [len(poly.faces[f]) for f in faces]),
                                     [len(loop) for loop in loops]))
            outer += [np.asarray(poly.faces[f][0]) + n_v for f in faces]  # one per face, in face order
            floating += [(k, z0, V[np.asarray(poly.faces[f][0])], n_f + j) for j, f in enumerate(faces)
                         if normals[f, 2] < -0.5]
            face_bld += [k] * len(faces)
            face_z0 += [z0] * len(faces)
            n_v += len(V)
            n_f += len(faces)
    if not n_f:
        return lift
    V = np.concatenate(Vs)
    v, face = np.concatenate(v_parts), np.concatenate(f_parts)
    on = np.abs(V[:, 2]) <= tol.precision
    n_on = np.bincount(face, on[v], minlength=n_f)
    wall = (n_on > 0) & (n_on < np.bincount(face, minlength=n_f))  # partly on the ground
    top = np.full(n_f, np.inf)
    np.minimum.at(top, face[~on[v]], V[v[~on[v]], 2])
    top = np.array(face_z0) + top - clear
    bld = np.array(face_bld, dtype=np.int64)
    sel = on[v] & wall[face]
    pts, limit, owner = [V[v[sel], :2]], [top[face[sel]]], [bld[face[sel]]]
    # the outer loops' ground edges (both ends on the ground), sampled every res/2
    o, o_next, o_face = _loop_edges(outer)
    sel = on[o] & on[o_next] & wall[o_face]
    pa, pb = V[o[sel], :2], V[o_next[sel], :2]
    L = np.hypot(*(pb - pa).T)
    n = np.maximum(2, np.ceil(L / max(res / 2, 0.5)).astype(np.int64) + 1)
    s = _linspaces(n)[:, None]
    pts.append(np.repeat(pa, n, axis=0) * (1 - s) + np.repeat(pb, n, axis=0) * s)
    limit.append(np.repeat(top[o_face[sel]], n))
    owner.append(np.repeat(bld[o_face[sel]], n))
    for k, z0, P3, f in floating:  # floating, looking down
        if n_on[f] == 0:
            pts.append(np.vstack([P3[:, :2], P3[:, :2].mean(axis=0)]))
            limit.append(np.full(len(P3) + 1, z0 + P3[:, 2].min() - clear))
            owner.append(np.full(len(P3) + 1, k, dtype=np.int64))
    over = ground.sample(np.concatenate(pts)) - np.concatenate(limit)  # one call for all buildings
    np.maximum.at(lift, np.concatenate(owner), over)
    return lift


def _face_frames(per_polys) -> iter:
    """Per polyhedron of per_polys (lists of :func:`prepare`'s per-polyhedron tuples), in order:
    (its side faces with an area, the number of side faces without one, their plane bases u (f,3)
    and v (f,3)); the bases of all faces from one :func:`plane_bases` call (the same bits)."""
    sel, skipped, normals = [], [], []
    for per_poly in per_polys:
        for _, _, is_bottom, n in per_poly:
            no_area = np.linalg.norm(n, axis=1) < 0.5  # unit or zero normals
            side = ~np.array(is_bottom, dtype=bool)
            skipped.append(int(np.sum(no_area & side)))
            sel.append(np.flatnonzero(~no_area & side))
            normals.append(n[sel[-1]])
    if not sel:
        return iter(())
    us, vs = plane_bases(np.concatenate(normals).reshape(-1, 3))
    ends = np.cumsum([len(f) for f in sel])
    return ((f.tolist(), k, us[e - len(f):e], vs[e - len(f):e]) for f, k, e in zip(sel, skipped, ends.tolist()))


def _face_loops(items) -> list:
    """Per (gid, faces) of items (a polyhedron's global ids of its vertices and the faces taken):
    each face's loops as lists of global ids gid[loop], without repeats of a point (a collapsed
    edge), only loops of 3 or more points left: [[[ids, ...], ...] per face] per item, all items'
    loops in a few array calls."""
    if not items:
        return []
    gids = [gid for gid, _ in items]
    base = np.cumsum([0] + [len(g) for g in gids[:-1]])
    loops = [loop for _, faces in items for face in faces for loop in face]
    n_loops = np.array([sum(map(len, faces)) for _, faces in items], dtype=np.int64)
    size = np.fromiter(map(len, loops), dtype=np.int64, count=len(loops))
    local = np.fromiter(chain.from_iterable(loops), dtype=np.int64, count=int(size.sum()))
    g = np.concatenate(gids)[local + np.repeat(np.repeat(base, n_loops), size)]
    prev = np.arange(-1, len(g) - 1)
    prev[np.cumsum(size) - size] = np.cumsum(size) - 1
    keep = g != g[prev]
    n_kept = np.bincount(np.repeat(np.arange(len(loops)), size), keep, minlength=len(loops)).astype(np.int64)
    ids = g[keep].tolist()
    ends = np.cumsum(n_kept).tolist()
    kept = [ids[e - k:e] for e, k in zip(ends, n_kept.tolist())]
    out, i = [], 0
    for _, faces in items:
        per_face = []
        for face in faces:
            per_face.append([loop for loop in kept[i:i + len(face)] if len(loop) >= 3])
            i += len(face)
        out.append(per_face)
    return out


def _loop_edges(loops):
    """The edges of closed loops (index arrays): (start (e,), end (e,), loop of each edge (e,))."""
    a, of, _, nxt, _ = ring_table([np.asarray(loop) for loop in loops])
    return a, a[nxt], of


def _linspaces(n: np.ndarray) -> np.ndarray:
    """np.linspace(0, 1, k) for every k >= 2 of n, concatenated (the same values, bit for bit)."""
    start = np.cumsum(n) - n
    t = (np.arange(int(n.sum())) - np.repeat(start, n)) * np.repeat(1.0 / (n - 1), n)
    t[start + n - 1] = 1.0
    return t
