"""Courtyards that pinch the terrain: a hole touching the outline at a point, or one too narrow to mesh.

The union of the ground-standing footprints is what the terrain is cut by. Two kinds of hole in
it (a courtyard: one footprint's inner ring, or the space several footprints enclose) give a
surface no volume mesher takes, though each polygon is valid OGC:

* a hole that touches its polygon's outer ring (or another hole) at a point: the courtyard's
  walls and the outer walls meet along one vertical line from the ground to the roof (a
  non-manifold wall edge, or two coincident ones), and the terrain is pinched at that point. It
  is *bridged*: the part of the hole within a square ``bridge_width`` wide centred on the touch
  point is filled (as the union engine bridges parts touching at a point), so the courtyard no
  longer reaches the outside; the outline is unchanged.
* a hole narrower than ``snap`` (no circle that wide fits inside: Helsinki, a 3 mm sliver left
  between three city-block buildings meeting at a point next to a wall) is a hairline gap the
  snap stage left enclosed: it is filled whole.

Each fill becomes a new ground-standing part (base 0) of the feature of the lowest footprint it
overlaps, with that footprint's top (above it, the taller neighbours' walls stand on its roof), and
that feature's record says ``hole touching at a point bridged`` or ``narrow courtyard filled``,
with the place, the width and the area. The union is taken again after the fills (up to three
rounds), so a fill that leaves a remnant is followed by another.

Units: metres, local frame.
"""
from __future__ import annotations

import numpy as np

from cityseam.core.geometry import ring_area
from cityseam.core.model import Footprint
from cityseam.core.tolerances import Tolerances

R_BRIDGED = "hole touching at a point bridged"
R_NARROW_HOLE = "narrow courtyard filled"


def _last_parts(footprints: list[Footprint]) -> dict[str, int]:
    """Per feature, its highest part number (a new part of it gets the next one)."""
    last: dict[str, int] = {}
    for f in footprints:
        last[f.fid] = max(last.get(f.fid, -1), f.part)
    return last


def fill_pinching_courtyards(footprints: list[Footprint], records: dict, bridge_width: float, snap: float,
                             tol: Tolerances) -> list[Footprint]:
    """Footprints with the holes of their ground union that touch at a point bridged and those
    narrower than ``snap`` filled (see the module doc).

    bridge_width (m): the bridge's width, at least 20 grid steps (0 = no bridges); snap (m): the
    narrowest courtyard kept (0 = none filled). records: {fid: FeatureRecord}; the owner of each
    fill gets a repair reason. Returns the footprints with the fills appended (the input list is
    not changed).
    """
    out = list(footprints)
    if bridge_width <= 0 and snap <= 0:
        return out
    half = 0.5 * max(float(bridge_width), 20.0 * tol.precision) if bridge_width > 0 else 0.0
    next_part = _last_parts(out)
    done: set = set()  # touch points and narrow holes handled (grid keys): each at most once
    for _ in range(3):
        fills = _fills(out, half, snap, tol, done)
        if not fills:
            break
        for shell, k, msg in fills:
            host = out[k]
            next_part[host.fid] += 1
            out.append(Footprint(fid=host.fid, building_id=host.building_id, shell=shell, holes=[], base=0.0,
                                 top=host.top, part=next_part[host.fid]))
            if host.fid in records:
                records[host.fid].repair(msg)
    return out


def _fills(out: list[Footprint], half: float, snap: float, tol: Tolerances, done: set) -> list:
    """This round's fills: [(shell (n,2) CCW, index of the host footprint in ``out``, reason)]."""
    import shapely

    prec = tol.precision
    ground = [i for i, f in enumerate(out) if f.base <= prec]
    if not ground:
        return []
    polys = [shapely.Polygon(out[i].shell, out[i].holes) for i in ground]
    if not any(f.holes for f in (out[i] for i in ground)) and len(ground) < 3:
        return []  # no courtyard can exist
    union = shapely.unary_union(polys, grid_size=prec)
    tree = shapely.STRtree(polys)
    fills = []
    for g in getattr(union, "geoms", [union]):
        if g.geom_type != "Polygon" or not g.interiors:
            continue
        outer = shapely.Polygon(g.exterior)
        holes = [shapely.Polygon(h) for h in g.interiors]
        rings = [g.exterior, *g.interiors]
        if snap > 0:
            for h in holes:
                key = ("narrow", round(h.centroid.x / prec), round(h.centroid.y / prec))
                if key in done or not h.buffer(-0.5 * snap).is_empty:
                    continue
                done.add(key)
                width = 4.0 * float(h.area) / max(float(h.length), prec)  # a strip's mean width
                got = _fill(h, outer, [o for o in holes if o is not h], polys, tree, ground, out, prec)
                if got is not None:
                    shell, k, area = got
                    c = h.representative_point()
                    fills.append((shell, k, f"{R_NARROW_HOLE}: a courtyard about {width * 1000:.1f} mm wide at "
                                            f"({c.x:.3f}, {c.y:.3f}) (local frame), narrower than snap_gap, "
                                            f"filled ({area:.4f} m2, top {out[k].top:g} m)"))
        if half <= 0:
            continue
        for p, touching, what in _touch_points(rings, prec):
            key = ("touch", round(p[0] / prec), round(p[1] / prec))
            if key in done:
                continue
            done.add(key)
            box = shapely.box(p[0] - half, p[1] - half, p[0] + half, p[1] + half)
            target = _areal(shapely.intersection(shapely.unary_union([holes[j - 1] for j in touching]), box,
                                                 grid_size=prec))
            others = [holes[j - 1] for j in range(1, len(rings)) if j not in touching]
            got = _fill(target, shapely.intersection(outer, box), others, polys, tree, ground, out, prec)
            if got is not None:
                shell, k, area = got
                fills.append((shell, k, f"{R_BRIDGED}: a courtyard touching {what} at ({p[0]:.3f}, {p[1]:.3f}) "
                                        f"(local frame), filled {2 * half:.2f} m wide there ({area:.4f} m2, "
                                        f"top {out[k].top:g} m)"))
    return fills


def _touch_points(rings: list, prec: float) -> list:
    """The points where a hole of a polygon touches its outer ring or another hole: [(point (2,),
    the indices (into rings, 1..) of the holes through it, "the outline" or "another courtyard")]."""
    import shapely

    found: dict = {}
    for i in range(len(rings)):
        for j in range(max(1, i + 1), len(rings)):
            x = shapely.intersection(rings[i], rings[j])
            if x.is_empty:
                continue
            for q in shapely.get_coordinates(x):
                key = (round(q[0] / prec), round(q[1] / prec))
                p, holes, outline = found.get(key, (q, set(), False))
                holes.update({j} | ({i} if i > 0 else set()))
                found[key] = (p, holes, outline or i == 0)
    return [(np.asarray(p, float), sorted(h), "the outline" if o else "another courtyard")
            for p, h, o in found.values()]


def _areal(g):
    """The polygons of an overlay's result (a grid-snapped overlay may give a collection with lines)."""
    import shapely

    if g.geom_type in ("Polygon", "MultiPolygon"):
        return g
    return shapely.unary_union([q for q in getattr(g, "geoms", []) if q.geom_type in ("Polygon", "MultiPolygon")]
                               or [shapely.Polygon()])


def _fill(target, outer, others: list, polys: list, tree, ground: list, out: list, prec: float):
    """The shell of a fill covering ``target`` (a part of the union's holes), grown 2 grid steps into
    the footprints around it (so that the union absorbs it whatever the rounding of its corners) but
    kept inside ``outer`` (the outline, and for a bridge its square) and out of the ``others`` holes, and the
    host (the lowest ground footprint it overlaps): (shell (n,2) CCW, index into out, area m2 of the
    target), or None when there is nothing to fill or no single polygon results."""
    import shapely

    if target.is_empty or target.area <= 0:
        return None
    grown = shapely.buffer(target, 2.0 * prec, join_style="mitre", mitre_limit=2.0)
    fill = _areal(shapely.intersection(grown, outer, grid_size=prec))
    if others:
        fill = _areal(shapely.difference(fill, shapely.unary_union(others), grid_size=prec))
    fill = _areal(shapely.union(fill, target, grid_size=prec))
    if fill.geom_type == "MultiPolygon":
        fill = max(fill.geoms, key=lambda q: q.area)
    if fill.geom_type != "Polygon" or fill.is_empty or not fill.is_valid:
        return None
    near = [int(k) for k in tree.query(fill, predicate="intersects")
            if shapely.intersection(polys[int(k)], fill).area > 0]
    if not near:
        return None
    k = min(near, key=lambda j: (out[ground[j]].top, j))
    shell = np.asarray(fill.exterior.coords)[:-1]
    if ring_area(shell) < 0:
        shell = shell[::-1]
    return shell, ground[k], float(target.area)
