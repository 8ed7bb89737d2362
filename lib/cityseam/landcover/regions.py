"""The land-cover classes as disjoint regions of the terrain, every polygon accounted for."""
from __future__ import annotations

import numpy as np


def _polygonal(geom):
    """The polygonal part of a geometry (a collection's polygons), possibly empty."""
    from .read import _polygonal as polygonal

    return polygonal(geom)


def _opening(geom, r: float):
    """geom without its parts narrower than 2 r (mitred buffers in and out, kept inside geom)."""
    if r <= 0 or geom.is_empty:
        return geom
    return geom.buffer(-r, join_style="mitre").buffer(r, join_style="mitre").intersection(geom)


def class_regions(lc, boundary: np.ndarray, footprints: list, snap: float, precision: float) -> list:
    """The regions [(LandClass, shapely (Multi)Polygon)] of the classes of ``lc``, in priority order.

    boundary: the terrain's (k,2) CCW outer edge; footprints: the buildings' footprint polygons (local
    frame). A region is its class's polygons, united, snapped onto the building outlines and onto the
    regions before it within ``snap`` (m), inside the terrain (the boundary shrunk by ``snap``: no class
    reaches the domain's edge) minus the footprints minus the regions before it, without parts
    narrower than ``snap``; the default class's thin leftovers (gaps narrower than snap between
    regions, or between a region and a building) are merged into the region that borders them most.
    Each record of ``lc.records`` gets its status: used, clipped (with why: outside the terrain,
    under a building, under a class before it, a thin part dropped), merged (a sliver taken in) or
    rejected (nothing left, with why)."""
    import shapely

    q = precision
    inner = shapely.Polygon(boundary).buffer(-snap, join_style="mitre")
    fp = shapely.union_all(footprints, grid_size=q) if footprints else shapely.Polygon()
    terrain = shapely.difference(inner, fp, grid_size=q)
    outline = fp.boundary
    taken = shapely.Polygon()
    regions = []
    for c in lc.classes:
        u = shapely.union_all([g for _, g in c.polys], grid_size=q) if c.polys else shapely.Polygon()
        if not u.is_empty and not outline.is_empty:
            u = shapely.snap(u, outline, snap)
        if not u.is_empty and not taken.is_empty:
            u = shapely.snap(u, taken.boundary, snap)
        u = _polygonal(shapely.make_valid(u) if not u.is_valid else u)
        # (the overlays keep their polygonal parts: an edge snapped onto another leaves lines behind,
        # which GEOS refuses as mixed-dimension input to the next overlay)
        reg = _polygonal(shapely.difference(_polygonal(shapely.intersection(u, terrain, grid_size=q)), taken,
                                            grid_size=q))
        reg = _opening(reg, 0.5 * snap)
        reg = shapely.set_precision(shapely.make_valid(reg), q)
        reg = shapely.union_all([g for g in getattr(reg, "geoms", [reg]) if g.geom_type == "Polygon"
                                 and g.area > snap * snap])
        regions.append([c, reg])
        taken = shapely.union_all([taken, reg], grid_size=q)
    # the default class's slivers go to the region that borders each the most
    rest = shapely.difference(terrain, taken, grid_size=q)
    thin = shapely.difference(rest, _opening(rest, 0.5 * snap), grid_size=q)
    merged_into: dict[int, int] = {}
    for piece in getattr(thin, "geoms", [thin]):
        if piece.is_empty or piece.geom_type != "Polygon":
            continue
        shared = [shapely.intersection(piece.boundary, r.boundary).length if not r.is_empty else 0.0
                  for _, r in regions]
        if shared and max(shared) > 0:
            k = int(np.argmax(shared))
            regions[k][1] = shapely.set_precision(shapely.union_all([regions[k][1], piece], grid_size=q), q)
            merged_into[k] = merged_into.get(k, 0) + 1
    _account(lc, regions, inner, fp, merged_into)
    return [(c, r) for c, r in regions]


def _account(lc, regions, inner, fp, merged_into) -> None:
    """Each record's status and reasons from what is left of its polygon in its class's region."""
    by_class = {c.name: (k, r) for k, (c, r) in enumerate(regions)}
    earlier = {}
    import shapely

    acc = shapely.Polygon()
    for c, r in regions:
        earlier[c.name] = acc
        acc = shapely.union_all([acc, r])
    for rec in lc.records:
        g = rec.pop("_geom", None)
        if g is None:
            continue
        k, reg = by_class[rec["class"]]
        area = g.area
        kept = shapely.intersection(g, reg).area if not reg.is_empty else 0.0
        why = []
        if shapely.difference(g, inner).area > 1e-6 * area:
            why.append("outside the terrain (clipped at the domain's edge)")
        if not fp.is_empty and shapely.intersection(g, fp).area > 1e-6 * area:
            why.append("under a building (dropped)")
        if not earlier[rec["class"]].is_empty and shapely.intersection(g, earlier[rec["class"]]).area > 1e-6 * area:
            why.append("under a class of higher priority")
        if kept <= 1e-9 * max(area, 1.0):
            rec["status"] = "rejected"
            rec["reasons"] += why or ["narrower than [landcover] snap (merged into its surroundings)"]
        elif kept < area * (1 - 1e-6) - 1e-9:
            rec["status"] = "clipped"
            rec["reasons"] += why or ["thin parts narrower than [landcover] snap dropped"]
        elif k in merged_into:
            rec["status"] = "merged"
            rec["reasons"].append(f"its class took in {merged_into[k]} sliver(s) narrower than [landcover] snap")
