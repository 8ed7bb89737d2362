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

Not filled: wedges whose tip is a crossing of two edges rather than a vertex (not seen in city
data), and a fill that would cover more than the wedge (a neighbour thinner than the overlap):
those are left as they are.

Units: metres, local frame; angles in degrees.
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import ring_area
from .model import Footprint
from .tolerances import Tolerances

R_WEDGE = "terrain wedge filled"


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
    # every ring vertex, its in-ray (towards the previous vertex) and out-ray (towards the next)
    rings, owner = [], []
    for k, i in enumerate(ground):
        f = footprints[i]
        for ring in [f.shell, *f.holes]:
            rings.append(ring)
            owner.append(k)
    n = np.array([len(r) for r in rings])
    P = np.concatenate(rings)
    own = np.repeat(np.array(owner), n)
    first = np.repeat(np.cumsum(n) - n, n)
    pos = np.arange(len(P)) - first
    nxt = first + (pos + 1) % np.repeat(n, n)
    prv = first + (pos - 1) % np.repeat(n, n)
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
    if not len(cand):
        return list(footprints)
    seen: set = set()
    fills: list[Footprint] = []
    next_part: dict[str, int] = {}
    for f in footprints:
        next_part[f.fid] = max(next_part.get(f.fid, -1), f.part)
    for c in cand.tolist():
        v = P[c]
        key = (round(v[0] / prec), round(v[1] / prec))
        if key in seen:
            continue
        seen.add(key)
        local = sorted(by_point.get(c, set()) | {int(own[c])})
        union = shapely.unary_union([polys[k] for k in local], grid_size=prec)
        for alpha, vert, d1, l1, d2, l2 in _sectors(union, v, near):
            if alpha >= theta:
                continue
            L = min(width / (2.0 * math.sin(0.5 * max(alpha, 1e-9))), 0.9 * l1, 0.9 * l2)
            delta = 5.0 * prec
            n1 = np.array([d1[1], -d1[0]])  # clockwise of d1: the building side
            n2 = np.array([-d2[1], d2[0]])  # counter-clockwise of d2: the building side
            p1 = tol.snap(vert + L * d1 + delta * n1)
            p2 = tol.snap(vert + L * d2 + delta * n2)
            tri = shapely.Polygon([vert, p1, p2])
            if not tri.is_valid or tri.area <= tol.min_area or ring_area(np.array([vert, p1, p2])) <= 0:
                continue
            near_polys = area_tree.query(tri)
            cover = shapely.unary_union([polys[k] for k in near_polys.tolist()])
            wedge = 0.5 * L * L * math.sin(alpha)
            if tri.difference(cover).area > 1.01 * wedge + L * prec:
                continue  # the fill would cover more than the wedge
            tops = []
            for p in (p1, p2):
                inside = [k for k in near_polys.tolist() if polys[k].contains(shapely.Point(p))]
                if not inside:
                    break
                kt = max(inside, key=lambda k: footprints[ground[k]].top)
                tops.append((footprints[ground[kt]].top, kt))
            if len(tops) < 2:
                continue
            top, kown = min(tops)
            host = footprints[ground[kown]]
            other = footprints[ground[max(tops)[1]]]
            next_part[host.fid] += 1
            shell = np.array([vert, p1, p2])
            fills.append(Footprint(fid=host.fid, building_id=host.building_id, shell=shell, holes=[], base=0.0,
                                   top=float(top), part=next_part[host.fid]))
            between = "a slot of its own outline" if other.fid == host.fid else f"it and feature {other.fid}"
            deg = math.degrees(alpha)
            msg = (f"{R_WEDGE}: {deg:.1f}" if deg >= 0.1 else f"{R_WEDGE}: {deg:.2g}") + (
                f" deg of terrain between {between} at ({vert[0]:.3f}, {vert[1]:.3f}) (local frame), "
                f"filled {L:.2f} m deep ({tri.area:.2f} m2, top {top:g} m)")
            if host.fid in records:
                records[host.fid].repair(msg)
    return list(footprints) + fills
