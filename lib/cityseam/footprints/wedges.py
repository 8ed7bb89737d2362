"""Terrain wedges: fill the tip of a sharp wedge of terrain between ground-standing footprints.

Where two ground-standing footprints touch at a point (or a vertex of one lies on the other's
edge), or one footprint has a narrow slot, the terrain between them can form a wedge with a
tiny angle at the contact point. Any triangulation of that terrain has a triangle with an angle
of at most the wedge's angle there (Cape Town: two OSM row houses meet at 2.0 deg, which gives
Qt 0.05), and a CFD mesh cannot resolve a gap that narrow anyway. So the tip of every terrain
wedge sharper than ``angle_deg`` is filled with a triangular part from the contact point to where
the wedge is ``width`` wide (at most 0.9 of either side's length), standing on the ground with
the lower of the two neighbouring tops. The fill overlaps its neighbours by a few grid steps
(its far corners lie inside them), so the union absorbs it without slivers; the terrain corners
it leaves are about 90 deg. The fill becomes a new part of the lower neighbour's feature, whose
record says ``terrain wedge filled`` with the angle, place, length and area.

Where the tip is a crossing of two edges rather than a vertex (two walls facing each other, drawn
a fraction of a degree apart: Boston has dozens, e.g. 0.23 deg with the nearest corner 58 mm off
the other's wall, beyond snap_gap), the union's vertex there is rounded to the grid, which at such
an angle moves the tip by decimetres along the walls; so that fill does not start at the tip: it
runs along the wedge's bisector from behind the crossing (inside both parts) to where the wedge is
``width`` wide, or to the shorter side's end where the wedge ends first, and is wider than the
wedge there, so that only its far end crosses the walls (at about 90 deg); a rectangle, or a
triangle with its tip in the overlap where the walls do not run on far enough behind the crossing.
It adds nothing but the wedge (checked). The record says ``where their edges cross``.

Not filled: a fill that would cover more than the wedge (a neighbour thinner than the overlap):
those are left as they are.

Roof wedges (:func:`cut_roof_wedges`, run first): a lower part overlapping a taller one whose edge
leaves the taller one's wall at a sharp angle, outside it, and crosses back into it within
``width``, has a wedge of roof against that wall; it is cut off (``roof wedge cut``). A lower
part's tip as sharp along a taller one's wall (:func:`raise_roof_tips`, run last) is given to the
taller one (``roof tip raised``).

Units: metres, local frame; angles in degrees.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from cityseam.core.geometry import angle_between, ring_area, ring_table
from cityseam.core.model import Footprint
from cityseam.core.tolerances import Tolerances

R_WEDGE = "terrain wedge filled"


def _last_parts(footprints: list[Footprint]) -> dict[str, int]:
    """Per feature, its highest part number (a new part of it gets the next one)."""
    last: dict[str, int] = {}
    for f in footprints:
        last[f.fid] = max(last.get(f.fid, -1), f.part)
    return last


def _edge_frame(P: np.ndarray, nxt: np.ndarray, s: int):
    """Ring edge s (from P[s] to P[nxt[s]]): its start, unit direction, length and left normal (the
    ring's inside for a counter-clockwise shell); direction and normal are zero for a null edge."""
    a0 = P[s]
    w = P[nxt[s]] - a0
    length = float(np.hypot(*w))
    u = w / length if length > 0 else np.zeros(2)
    return a0, u, length, np.array([-u[1], u[0]])


def _sectors(union, v: np.ndarray, near: float):
    """Terrain sectors at the union vertex closest to v (within ``near``): a list of
    (angle rad, vertex (2,), d1 (2,) unit, len1, d2 (2,) unit, len2): terrain lies counter-clockwise
    from d1 to d2 (d1 along an edge that ends at the vertex, d2 along one that starts there)."""
    import shapely

    polys = list(getattr(union, "geoms", [union]))
    rays = []  # (angle, kind, direction, length); kind 0: edge ending here (terrain ccw of it)
    vert = None
    for g in polys:
        g = shapely.geometry.polygon.orient(g, 1.0)  # building on the left of every ring
        for ring in [g.exterior, *g.interiors]:
            c = np.asarray(ring.coords)[:-1]
            d = np.linalg.norm(c - v, axis=1)
            for i in np.flatnonzero(d <= near).tolist():
                vert = c[i] if vert is None else vert
                for other, kind in ((c[i - 1], 0), (c[(i + 1) % len(c)], 1)):
                    e = other - c[i]
                    L = float(np.hypot(*e))
                    if L > 0:
                        rays.append((math.atan2(e[1], e[0]), kind, e / L, L))
    if vert is None or len(rays) < 2:
        return []
    rays.sort(key=lambda r: (r[0], r[1]))
    out = []
    for k, (a1, kind, d1, l1) in enumerate(rays):
        if kind != 0:
            continue
        a2, kind2, d2, l2 = rays[(k + 1) % len(rays)]
        if kind2 != 1:
            continue
        out.append(((a2 - a1) % (2.0 * math.pi), vert, d1, l1, d2, l2))
    return out


def fill_terrain_wedges(footprints: list[Footprint], records: dict, angle_deg: float, width: float,
                        tol: Tolerances) -> list[Footprint]:
    """Footprints with the tips of sharp terrain wedges filled (see the module doc).

    records: {fid: FeatureRecord}; the owner of each fill gets a ``terrain wedge filled`` repair.
    Returns the footprints with the fills appended (the input list is not changed).
    """
    import shapely

    if angle_deg <= 0 or not footprints:
        return list(footprints)
    theta = math.radians(angle_deg)
    prec = tol.precision
    near = 2.0 * prec
    ground = [i for i, f in enumerate(footprints) if f.base <= prec]
    if not ground:
        return list(footprints)
    polys = [shapely.Polygon(footprints[i].shell, footprints[i].holes) for i in ground]
    items, area_tree = _wedge_candidates(footprints, ground, polys, theta, near, prec)
    if not items:
        return list(footprints)
    seen: set = set()
    fills: list[Footprint] = []
    next_part = _last_parts(footprints)
    for v, local, crossing in items:
        key = (round(v[0] / prec), round(v[1] / prec))
        if key in seen:
            continue
        seen.add(key)
        union = shapely.unary_union([polys[k] for k in local], grid_size=prec)
        for alpha, vert, d1, l1, d2, l2 in _sectors(union, v, near):
            if alpha >= theta:
                continue
            got = _wedge_shell(v, vert, crossing, alpha, d1, l1, d2, l2, width, polys, area_tree, tol)
            if got is None:
                continue
            shell, L, wedge, ends, tri, near_polys = got
            tops = _fill_tops(footprints, ground, polys, near_polys, ends)
            if tops is None:
                continue
            top, kown = min(tops[:2])
            host = footprints[ground[kown]]
            other = footprints[ground[max(tops[:2])[1]]]
            next_part[host.fid] += 1
            fills.append(Footprint(fid=host.fid, building_id=host.building_id, shell=shell, holes=[], base=0.0,
                                   top=float(top), part=next_part[host.fid]))
            between = "a slot of its own outline" if other.fid == host.fid else f"it and feature {other.fid}"
            deg = math.degrees(alpha)
            msg = (f"{R_WEDGE}: {deg:.1f}" if deg >= 0.1 else f"{R_WEDGE}: {deg:.2g}") + (
                f" deg of terrain between {between} at ({vert[0]:.3f}, {vert[1]:.3f}) (local frame), "
                + ("where their edges cross, " if crossing is not None else "") +
                f"filled {L:.2f} m deep ({tri.area:.2f} m2, top {top:g} m)")
            if host.fid in records:
                records[host.fid].repair(msg)
    return list(footprints) + fills


def _wedge_candidates(footprints: list[Footprint], ground: list[int], polys: list, theta: float, near: float,
                      prec: float):
    """The places where a terrain wedge sharper than theta may lie: (items, area_tree).

    items: (point (2,), [ground indices of the footprints there], crossing segments or None) per
    vertex or edge crossing to look at; area_tree: an STRtree of ``polys``, the ground footprints'
    polygons. theta rad; near, prec m.
    """
    import shapely

    # every ring vertex, its in-ray (towards the previous vertex) and out-ray (towards the next)
    rings, owner = [], []
    for k, i in enumerate(ground):
        f = footprints[i]
        for ring in [f.shell, *f.holes]:
            rings.append(ring)
            owner.append(k)
    P, ring_of, first, nxt, prv = ring_table(rings)
    own = np.array(owner)[ring_of]
    ray_in = np.arctan2(*(P[prv] - P).T[::-1])
    ray_out = np.arctan2(*(P[nxt] - P).T[::-1])
    len_in = np.linalg.norm(P[prv] - P, axis=1)
    len_out = np.linalg.norm(P[nxt] - P, axis=1)
    two_pi = 2.0 * math.pi
    # candidates: a vertex whose own terrain angle is sharp (a slot: ccw from in-ray to out-ray) ...
    slot = np.flatnonzero((ray_out - ray_in) % two_pi < theta)
    # ... or one within 2 grid steps of another footprint's boundary segment where a sector of
    # terrain narrower than theta can lie between one of its edges and that segment: terrain is
    # ccw of an in-ray and of a segment's backward ray, cw of an out-ray and of a segment's
    # forward ray (building on the left of every ring; collinear shared walls have no sector)
    segs = shapely.linestrings(np.stack([P, P[nxt]], axis=1))
    pi, si = shapely.STRtree(segs).query(shapely.points(P), predicate="dwithin", distance=near)
    other = own[si] != own[pi]
    pi, si = pi[other], si[other]
    by_point: dict[int, set] = {}
    for p, g in zip(pi.tolist(), own[si].tolist()):
        by_point.setdefault(p, set()).add(g)
    d = P[nxt[si]] - P[si]
    u = np.arctan2(d[:, 1], d[:, 0])
    # the segment runs on from the vertex forwards unless it ends there, backwards unless it starts
    # there (a vertex on a segment's end sees it one way only); lengths from the vertex
    fwd = np.linalg.norm(P[nxt[si]] - P[pi], axis=1)
    bwd = np.linalg.norm(P[si] - P[pi], axis=1)
    cands = [(slot, (ray_out[slot] - ray_in[slot]) % two_pi, ray_in[slot], np.minimum(len_in[slot], len_out[slot]))]
    for w, r0, length, runs in (((u - ray_in[pi]) % two_pi, ray_in[pi], np.minimum(len_in[pi], fwd), fwd > near),
                                ((ray_out[pi] - u - math.pi) % two_pi, u + math.pi, np.minimum(len_out[pi], bwd),
                                 bwd > near)):
        cands.append((pi[runs], w[runs], r0[runs], length[runs]))
    cp = np.concatenate([c[0] for c in cands])
    cw = np.concatenate([c[1] for c in cands])
    c0 = np.concatenate([c[2] for c in cands])
    cl = np.concatenate([c[3] for c in cands])
    # cheap tests before the exact one: the sector is sharp, it opens wider than 2 grid steps
    # within half its sides (else the union's snap rounding closes it), and a point on its
    # bisector there is in no footprint
    dist = np.minimum(20.0 * prec / np.maximum(cw, 1e-12), 0.5 * cl)
    ok = (cw < theta) & (dist * cw > near)
    cp, cw, c0, dist = cp[ok], cw[ok], c0[ok], dist[ok]
    q = P[cp] + dist[:, None] * np.stack([np.cos(c0 + 0.5 * cw), np.sin(c0 + 0.5 * cw)], axis=1)
    area_tree = shapely.STRtree(polys)
    hit, _ = area_tree.query(shapely.points(q), predicate="intersects")
    free = np.ones(len(cp), dtype=bool)
    free[hit] = False
    cand = np.unique(cp[free])
    # ... or a crossing of two footprints' edges at an angle below theta, their walls facing each
    # other (opposite directions), where the wedge's tip is no vertex (Boston 376/390: 0.23 deg, the
    # nearest vertex 58 mm from the other's wall, beyond snap_gap); its sectors are found like a
    # vertex's, at the union's vertex there
    items = [(P[c], sorted(by_point.get(c, set()) | {int(own[c])}), None) for c in cand.tolist()]
    items += _crossings(P, nxt, own, segs, theta, near)
    return items, area_tree


def _wedge_shell(v: np.ndarray, vert: np.ndarray, crossing, alpha: float, d1, l1: float, d2, l2: float,
                 width: float, polys: list, area_tree, tol: Tolerances):
    """The triangle that fills the tip of one sharp sector, or None when it would not fit.

    v: the place looked at; (alpha, vert, d1, l1, d2, l2): a sector of :func:`_sectors` there
    (rad, point, unit directions and lengths m of its sides); crossing: the crossing's segments
    (:func:`_crossings`) or None at a vertex. Returns (shell (3,2), depth L m, wedge area m2, the
    far corners, the triangle (shapely), indices of the polygons near it).
    """
    import shapely

    prec = tol.precision
    if crossing is None:
        L = min(width / (2.0 * math.sin(0.5 * max(alpha, 1e-9))), 0.9 * l1, 0.9 * l2)
        delta = 5.0 * prec
        n1 = np.array([d1[1], -d1[0]])  # clockwise of d1: the building side
        n2 = np.array([-d2[1], d2[0]])  # counter-clockwise of d2: the building side
        p1 = tol.snap(vert + L * d1 + delta * n1)
        p2 = tol.snap(vert + L * d2 + delta * n2)
        shell = np.array([vert, p1, p2])
        wedge = 0.5 * L * L * math.sin(alpha)
        ends = (p1, p2)
    else:
        got = _crossing_fill(v, vert, crossing, alpha, d1, l1, d2, l2, width, polys, area_tree, tol)
        if got is None:
            return None
        shell, L, wedge, ends = got
    tri = shapely.Polygon(shell)
    if not tri.is_valid or tri.area <= tol.min_area or ring_area(shell) <= 0:
        return None
    near_polys = area_tree.query(tri)
    cover = shapely.unary_union([polys[k] for k in near_polys.tolist()])
    if tri.difference(cover).area > 1.01 * wedge + L * prec:
        return None  # the fill would cover more than the wedge
    return shell, L, wedge, ends, tri, near_polys


def _fill_tops(footprints: list[Footprint], ground: list[int], polys: list, near_polys, ends) -> Optional[list]:
    """[(top m, ground index)] of the tallest footprint at each far corner of a fill; None when a corner is in none."""
    import shapely

    tops = []
    for p in ends:  # the far corners first: the fill's top is the lower of the two there
        inside = [k for k in near_polys.tolist() if polys[k].contains(shapely.Point(p))]
        if not inside:
            break
        kt = max(inside, key=lambda k: footprints[ground[k]].top)
        tops.append((footprints[ground[kt]].top, kt))
    if len(tops) < len(ends):
        return None
    return tops


def _crossings(P: np.ndarray, nxt: np.ndarray, own: np.ndarray, segs: np.ndarray, theta: float,
               near: float) -> list:
    """Crossings of two ground footprints' edges at an angle below theta whose directions are
    opposite (walls facing each other: one of the two sharp sectors at the crossing is terrain, the
    other the overlap): [(point (2,), footprints with a segment within ``near`` of it, the two
    segments' ends (4,2))]."""
    import shapely

    tree = shapely.STRtree(segs)
    i, j = tree.query(segs)  # boxes only; the exact tests in numpy (a "crosses" query took seconds)
    keep = (i < j) & (own[i] != own[j])
    i, j = i[keep], j[keep]
    u, w = P[nxt[i]] - P[i], P[nxt[j]] - P[j]
    nu, nw = np.linalg.norm(u, axis=1), np.linalg.norm(w, axis=1)
    sharp = -np.einsum("ij,ij->i", u, w) > math.cos(theta) * nu * nw
    i, j, u, w = i[sharp], j[sharp], u[sharp], w[sharp]

    def side(a, d, p):  # sign of the cross product (d, p - a)
        return np.sign(d[:, 0] * (p[:, 1] - a[:, 1]) - d[:, 1] * (p[:, 0] - a[:, 0]))

    # a proper crossing: each segment's ends strictly on either side of the other's line
    proper = ((side(P[i], u, P[j]) * side(P[i], u, P[nxt[j]]) < 0)
              & (side(P[j], w, P[i]) * side(P[j], w, P[nxt[i]]) < 0))
    i, j, u, w = i[proper], j[proper], u[proper], w[proper]
    if not len(i):
        return []
    cross = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
    d = P[j] - P[i]
    t = (d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0]) / cross
    X = P[i] + t[:, None] * u
    pk, sk = tree.query(shapely.points(X), predicate="dwithin", distance=near)
    by: dict = {}
    for p, s in zip(pk.tolist(), sk.tolist()):
        by.setdefault(p, set()).add(int(own[s]))
    return [(X[k], sorted(by.get(k, set()) | {int(own[i[k]]), int(own[j[k]])}),
             np.array([P[i[k]], P[nxt[i[k]]], P[j[k]], P[nxt[j[k]]]])) for k in range(len(i))]


def _crossing_fill(x: np.ndarray, vert0: np.ndarray, segs: np.ndarray, alpha: float, d1, l1: float, d2, l2: float,
                   width: float, polys: list, area_tree, tol: Tolerances):
    """The fill of a wedge whose tip is a crossing at x (the exact point; the union's vertex there is rounded to the
    grid, which at a fraction of a degree moves the tip by dm along the walls, so the fill cannot start at it; vert0
    is that vertex, d1, l1, d2, l2 the union's sides from it). Along the wedge's bisector from behind the crossing
    (in the overlap of the two, where both walls still run) to where the wedge is ``width`` wide or, if it ends
    first, to the shorter side's end; wider than the wedge there by a margin, so that its sides run inside the two
    parts and only its far end crosses their walls, at about 90 deg. A rectangle (its near end crosses the walls
    inside the parts, at about 90 deg too), or where the walls do not run far enough behind the crossing for its
    near corners, a triangle with its tip in the overlap. Either must add to the parts nothing but the wedge. segs:
    the crossing segments' ends (4,2). Returns (shell (k,2) ccw, depth, wedge area up to the depth, a point in
    either part beside the wedge) or None."""
    import shapely

    prec = tol.precision
    a = d1 + d2
    if np.hypot(*a) == 0:
        return None
    a = a / np.hypot(*a)
    n = np.array([-a[1], a[0]])
    half = 0.5 * alpha
    # the cheap tests the vertices had: the sector opens wider than 2 grid steps within half its
    # sides, and a point on its bisector there is in no footprint
    dist = min(20.0 * prec / max(alpha, 1e-12), 0.5 * min(l1, l2))
    if dist * alpha <= 2.0 * prec or len(area_tree.query(shapely.Point(x + dist * a), predicate="intersects")):
        return None
    depth = width / (2.0 * math.tan(half))
    ends = [None, None]  # the far corners on the d1 side (clockwise of the bisector) and the d2 side
    k = 0 if l1 <= l2 else 1
    if depth > min(l1, l2) * math.cos(half) - 20.0 * prec:
        # the wedge ends before it is width wide: the fill ends at the shorter side's end, that vertex
        # of the union being its corner (a corner a few mm short of it left a step of a few mm)
        ends[k] = tol.snap(vert0 + (l1 * d1 if k == 0 else l2 * d2))
        depth = float((ends[k] - x) @ a)
    behind = -max(float(np.min((segs[:2] - x) @ a)), float(np.min((segs[2:] - x) @ a)))
    if depth <= 0 or behind <= 0:
        return None
    back = min(10.0 * prec / max(alpha, 1e-12), 0.5 * behind)
    w = depth * math.tan(half) + 20.0 * prec
    side = depth / math.cos(half)
    wedge_tri = shapely.Polygon([x, x + side * d1, x + side * d2]).buffer(2.0 * prec)
    wedge = depth * depth * math.tan(half)
    far = [ends[0] if ends[0] is not None else x + depth * a - w * n,
           ends[1] if ends[1] is not None else x + depth * a + w * n]
    for shell in (np.array([x - back * a - w * n, *far, x - back * a + w * n]), np.array([x - back * a, *far])):
        shell = tol.snap(shell)
        fill = shapely.Polygon(shell)
        if not fill.is_valid or ring_area(shell) <= 0:
            continue
        cover = shapely.unary_union([polys[k] for k in area_tree.query(fill).tolist()])
        left = fill.difference(cover)
        if left.area > 1.01 * wedge + depth * prec or left.difference(wedge_tri).area > prec * prec:
            continue  # it would cover more than the wedge (a part ends behind the crossing, or is thin)
        probes = [x + 0.5 * depth * a + sign * (0.5 * depth * math.tan(half) + 10.0 * prec) * n for sign in (-1, 1)]
        return shell, depth, wedge, probes
    return None


R_ROOF_WEDGE = "roof wedge cut"


def cut_roof_wedges(footprints: list[Footprint], records: dict, angle_deg: float, width: float,
                    tol: Tolerances) -> list[Footprint]:
    """Footprints with sharp wedges of a lower part's roof outside a taller part's wall cut off.

    Where a vertex V of a lower ground part B lies on a taller part A's wall (within 2 grid steps
    outside it, or inside it by up to a tenth of ``width``, where the hairline snap pushes a
    corner), B's edge from V runs along that wall outside it (the two on the same side of
    it: B overlaps A), at an angle below ``angle_deg``, to B's vertex W at most ``width`` off the
    wall, and B's next edge from W crosses the same wall of A at C, the piece of B outside A is the
    thin triangle V, W, C: a wedge of B's roof against A's wall whose triangles are needles
    whatever the mesher does (Boston 6928 along 343: 0.4 deg over 37 m, 1 mm wide at V, 27 cm at
    W). It is cut off: V goes onto A's wall and W onto C (both on the grid, and added to A's
    outline, so the two share that edge exactly); the terrain then reaches A's wall. B's record says
    ``roof wedge cut`` with the angle, place, length and area, A's that the points were added.
    Not cut: a cut that would leave B invalid or change its area by more than the wedge.
    Returns a new list (the changed footprints are new objects).
    """
    import shapely

    out = list(footprints)
    if angle_deg <= 0 or len(out) < 2:
        return out
    theta = math.radians(angle_deg)
    prec = tol.precision
    near = 2.0 * prec
    ground = [i for i, f in enumerate(out) if f.base <= prec]
    if len(ground) < 2:
        return out
    # shells only: a courtyard's wedges are left alone
    P, own, first, nxt, prv = ring_table([out[i].shell for i in ground])
    tops = np.array([out[i].top for i in ground])
    segs = shapely.linestrings(np.stack([P, P[nxt]], axis=1))
    pi, si = shapely.STRtree(segs).query(shapely.points(P), predicate="dwithin", distance=max(near, 0.1 * width))
    keep = tops[own[pi]] < tops[own[si]] - prec
    pi, si = pi[keep], si[keep]
    cos_t = math.cos(theta)
    done: set = set()  # footprints (ground index) changed: one cut each per run, on the original rings
    cuts = []  # (kb, ka, {ring index: new point}, [points to add on A's segment s], s, message)
    for p, s in zip(pi.tolist(), si.tolist()):
        ka, kb = int(own[s]), int(own[p])
        if ka in done or kb in done:
            continue
        a0, ua, la, n_in = _edge_frame(P, nxt, s)  # n_in: into A
        if la <= 0:
            continue
        v = P[p]
        dv = float((v - a0) @ n_in)  # how far V is inside A
        if dv > 0.1 * width or dv < -near:
            continue  # V inside A (on its wall or where the hairline snap pushed it, 25 mm, is taken)
        for fwd in (True, False):
            iw = int(nxt[p]) if fwd else int(prv[p])  # W
            ix = int(nxt[iw]) if fwd else int(prv[iw])  # B's vertex after W
            w, x = P[iw], P[ix]
            e = w - v if fwd else v - w
            le = float(np.hypot(*e))
            if le <= 0 or float(e @ ua) < cos_t * le:
                continue
            off = -float((w - a0) @ n_in)
            if not (near < off <= width):
                continue
            # B's edge from W crosses A's wall s at C
            g = x - w
            den = float(g @ n_in)
            if den <= 0:
                continue  # it does not head into A
            r = off / den
            c = w + r * g
            tc, tv = float((c - a0) @ ua), float((v - a0) @ ua)
            if not (0 < r < 1) or not (0 < tc < la) or not (0 <= tv <= la) or (tc < tv if fwd else tc > tv):
                continue
            v2, c2 = tol.snap(a0 + tv * ua), tol.snap(c)
            if dv > 0:  # B outside A's wall: from where its edge V-W crosses it
                wedge = shapely.Polygon([v + dv / (dv + off) * (w - v), w, c]).area
            else:
                wedge = shapely.Polygon([v, w, c, a0 + tv * ua]).area
            # and what moving V onto the wall changes beside the wedge (its other edge)
            other = P[int(prv[p])] if fwd else P[int(nxt[p])]
            wedge_move = abs(float(ring_area(np.array([other, v, v2]))))
            alpha = math.degrees(math.atan2(off, abs(float((w - a0) @ ua) - tv)))
            msg = (f"{R_ROOF_WEDGE}: {alpha:.1f}" if alpha >= 0.1 else f"{R_ROOF_WEDGE}: {alpha:.2g}") + (
                f" deg of its roof outside feature {out[ground[ka]].fid}'s wall at ({v[0]:.3f}, {v[1]:.3f}) "
                f"(local frame), {le:.2f} m long and {off * 1000:.0f} mm wide at its end ({wedge:.2f} m2), cut off "
                f"(its outline put onto that wall)")
            pts = [v2, c2] if tv < tc else [c2, v2]  # in the order along A's segment
            cuts.append((kb, ka, {p - first[p]: v2, iw - first[iw]: c2}, pts, s - first[s], wedge, wedge_move, msg))
            done |= {ka, kb}
            break
    for kb, ka, moves, pts, s_loc, wedge, wedge_move, msg in cuts:
        fb, fa = out[ground[kb]], out[ground[ka]]
        rb = fb.shell.copy()
        for i, pt in moves.items():
            rb[i] = pt
        ra = np.insert(fa.shell, s_loc + 1, [q for q in pts if not np.any(np.all(fa.shell == q, axis=1))], axis=0)
        nb, na = shapely.Polygon(rb, fb.holes), shapely.Polygon(ra, fa.holes)
        old = shapely.Polygon(fb.shell, fb.holes)
        if not nb.is_valid or not na.is_valid or ring_area(rb) <= 0 or ring_area(ra) <= 0:
            continue
        slack = 0.05 * wedge + wedge_move + 2.0 * prec * float(np.hypot(*(pts[1] - pts[0])))
        if abs(old.area - nb.area - wedge) > slack:
            continue
        out[ground[kb]] = Footprint(fid=fb.fid, building_id=fb.building_id, shell=rb, holes=fb.holes, base=fb.base,
                                    top=fb.top, part=fb.part)
        out[ground[ka]] = Footprint(fid=fa.fid, building_id=fa.building_id, shell=ra, holes=fa.holes, base=fa.base,
                                    top=fa.top, part=fa.part)
        if fb.fid in records:
            records[fb.fid].repair(msg)
        if fa.fid in records and fa.fid != fb.fid:
            records[fa.fid].repair(f"{R_ROOF_WEDGE}: {len(pts)} vertex(es) of feature {fb.fid} put onto its outline "
                                   f"added to it (so the two share that edge)")
    return out


R_ROOF_TIP = "roof tip raised"


def raise_roof_tips(footprints: list[Footprint], records: dict, angle_deg: float, width: float,
                    tol: Tolerances) -> list[Footprint]:
    """Footprints with a lower part's sharp tips along a taller part's wall given to the taller part.

    Where a lower ground part B has a tip V sharper than ``angle_deg`` on a taller part A's wall
    (within 2 grid steps), one of its edges along that wall (its other end on the wall too) and the
    other leaving it, outside A, to B's vertex W at most ``width`` off the wall, B's roof there is a
    needle against A's wall (Boston 11892 along 4312: 1.55 deg, 2.4 m long, 66 mm wide at W). The
    tip is given to A: a new part of A's feature at A's top, from V and W (B's own vertices, so it
    ends exactly at B's wall) to a point a few grid steps inside A beside W; merged with A's roof it
    has no sharp corner, and B's roof ends at the step from W to A's wall. Both records say
    ``roof tip raised``. Not raised: a fill that would add anything outside the two, or one leaving
    a roof corner at W sharper than the angle.
    Returns the footprints with the fills appended (the input list is not changed).
    """
    import shapely

    if angle_deg <= 0 or len(footprints) < 2:
        return list(footprints)
    theta = math.radians(angle_deg)
    prec = tol.precision
    near = 2.0 * prec
    delta = 5.0 * prec
    ground = [i for i, f in enumerate(footprints) if f.base <= prec]
    if len(ground) < 2:
        return list(footprints)
    polys = [shapely.Polygon(footprints[i].shell, footprints[i].holes) for i in ground]
    P, own, first, nxt, prv = ring_table([footprints[i].shell for i in ground])
    a, b = P[prv] - P, P[nxt] - P
    cosang = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    sharp = np.flatnonzero(cosang > math.cos(theta))  # tips sharper than theta
    if not len(sharp):
        return list(footprints)
    tops = np.array([footprints[i].top for i in ground])
    segs = shapely.linestrings(np.stack([P, P[nxt]], axis=1))
    pi, si = shapely.STRtree(segs).query(shapely.points(P[sharp]), predicate="dwithin", distance=near)
    pi = sharp[pi]
    keep = tops[own[pi]] < tops[own[si]] - prec
    pi, si = pi[keep], si[keep]
    area_tree = shapely.STRtree(polys)
    next_part = _last_parts(footprints)
    fills: list[Footprint] = []
    seen: set = set()
    for p, s in zip(pi.tolist(), si.tolist()):
        if p in seen:
            continue
        ka, kb = int(own[s]), int(own[p])
        a0, ua, la, n_in = _edge_frame(P, nxt, s)
        if la <= 0:
            continue
        v = P[p]
        for iu, iw in ((int(prv[p]), int(nxt[p])), (int(nxt[p]), int(prv[p]))):
            u, w = P[iu], P[iw]
            if abs(float((u - a0) @ n_in)) > near or not (-near <= float((u - a0) @ ua) <= la + near):
                continue  # the tip's edge V-U does not run along A's wall
            off = -float((w - a0) @ n_in)
            t = float((w - a0) @ ua)
            if not (near < off <= width) or not (0 < t < la):
                continue
            pw = tol.snap(a0 + t * ua + delta * n_in)
            shell = np.array([v, w, pw])
            if ring_area(shell) < 0:
                shell = shell[::-1]
            fill = shapely.Polygon(shell)
            if not fill.is_valid or fill.area <= tol.min_area:
                continue
            cover = shapely.unary_union([polys[k] for k in area_tree.query(fill).tolist()])
            if fill.difference(cover).area > prec * prec or not polys[ka].contains(shapely.Point(pw)):
                continue
            iw2 = int(nxt[iw]) if iw == int(nxt[p]) else int(prv[iw])  # B's vertex after W
            d1, d2 = pw - w, P[iw2] - w
            if angle_between(d1, d2) < theta:
                continue
            seen.add(p)
            host, fb = footprints[ground[ka]], footprints[ground[kb]]
            next_part[host.fid] += 1
            fills.append(Footprint(fid=host.fid, building_id=host.building_id, shell=shell, holes=[], base=0.0,
                                   top=float(host.top), part=next_part[host.fid]))
            deg = math.degrees(math.acos(max(-1.0, min(1.0, float(cosang[p])))))
            what = f"{R_ROOF_TIP}: {deg:.2f} deg tip of "
            where = (f" at ({v[0]:.3f}, {v[1]:.3f}) (local frame), {float(np.hypot(*(w - v))):.2f} m long and "
                     f"{off * 1000:.0f} mm wide, raised to {host.top:g} m")
            if host.fid in records:
                records[host.fid].repair(what + f"feature {fb.fid}'s roof along this part's wall" + where)
            if fb.fid in records and fb.fid != host.fid:
                records[fb.fid].repair(what + f"its roof along feature {host.fid}'s wall" + where
                                       + f" as a part of feature {host.fid}")
            break
    return list(footprints) + fills
