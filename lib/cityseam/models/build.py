"""A 3D city model's buildings, checked, repaired, accounted for and united.

The stage between ingest and the surface for ``[buildings] source = "model"`` (the footprints
stage's counterpart; data flows one way: :mod:`cityseam.ingest.citymodel` -> here ->
:mod:`cityseam.union.walk3d_general` -> :mod:`cityseam.surface`):

1. :func:`load_model`: the model read, its CRS taken (or [model] crs assigned), coordinates shifted
   into the local frame, every part checked and repaired (:mod:`.repair`) or replaced by its LoD1
   prism; one FeatureRecord per building (used / repaired / fell_back / rejected, with reasons).
2. :func:`unite_model`: buildings whose footprints touch are one cluster; each cluster is placed
   with its lowest ground point at z = 0, the ground vertices of its parts (their GroundSurface
   rings, or their lowest points) within GROUND_SNAP of the building's lowest one moved down to
   z = 0 (the surface stage puts them on the terrain, so walls reach the ground and ground
   surfaces are replaced by the terrain), its parts made to meet face to face (:mod:`.conform`:
   shared walls that miss each other by up to CONFORM are cut at each other's corners) and united
   by the general walk (planar facets of any slope). Where a bridge cannot be built along a sloped
   contact the contacts stay separate shells; where the conformed parts fail, the parts as they
   came are tried; a cluster the walk cannot unite is retried building by building, then from the
   parts' LoD1 prisms.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from cityseam.core.model import REJECTED, REPAIRED, USED, Building, CitySeamError, FeatureRecord, Footprint, Frame
from cityseam.core.tolerances import Tolerances
from cityseam.footprints.load import FootprintSet

from .conform import conform_parts
from .repair import check_part, lod1_prism, part_footprint

FELL_BACK = "fell_back"
"""A building some of whose parts were replaced by their LoD1 prisms."""

GROUND_SNAP = 1.0
"""Ground vertices of a part at most this (m) above its building's lowest ground point are
moved down to the ground (a part higher up floats, as modelled)."""


@dataclass
class ModelSet(FootprintSet):
    """The checked model: FootprintSet's fields (footprints: each building's ground outline, for the
    extent and the DEM coverage; records: one per building) plus per building id its parts as
    (polyhedron, ground vertex indices) in the local frame at the model's heights (m)."""

    solids: dict = field(default_factory=dict)
    model_format: str = ""

    def summary(self) -> dict:
        out = super().summary()
        status = Counter(r.status for r in self.records)
        out["fell_back"] = status.get(FELL_BACK, 0)
        out["by_reason"] = dict(sorted(Counter(c for r in self.records for c in {_code(x) for x in r.reasons})
                                       .items(), key=lambda kv: (-kv[1], kv[0])))
        out["model_format"] = self.model_format
        out["parts"] = int(sum(len(v) for v in self.solids.values()))
        return out


def _code(reason: str) -> str:
    """'302 SHELL_NOT_CLOSED' of 'part X: 302 SHELL_NOT_CLOSED: ...'; the reason itself otherwise."""
    tail = reason.split(": ", 1)[1] if reason.startswith("part ") and ": " in reason else reason
    head = tail.split(":")[0]
    return head if head[:3].isdigit() else tail


def _frame(model, cfg_model: dict, cfg_project: dict):
    from cityseam.ingest import vector

    crs_text = model.crs or cfg_model.get("crs") or ""
    if not crs_text:
        raise CitySeamError(f"{model.path}: the model declares no CRS; set [model] crs (e.g. EPSG:7415)")
    if model.crs and cfg_model.get("crs") and cfg_model["crs"] != model.crs:
        crs_text = model.crs  # the file's own wins, as for footprints
    src = vector._srs_from_text(crs_text, f"{model.path}: CRS {crs_text!r}")
    wanted = cfg_project.get("crs") or ""
    target = vector._srs_from_text(wanted, f"[project] crs = {wanted!r}") if wanted else src
    if not vector._is_metric_projected(target):
        raise CitySeamError(f"{model.path}: the CRS {vector.crs_label(target)} is not projected in metres; set "
                            "[project] crs")
    return src, target


def load_model(cfg_model: dict, cfg_project: dict, tol: Tolerances, progress=None) -> ModelSet:
    """Read, frame, check and repair the [model] (see the module docstring)."""
    import shapely
    from osgeo import osr

    from cityseam.ingest import vector
    from cityseam.ingest.citymodel import read_city_model

    path = cfg_model["path"]
    model = read_city_model(path, str(cfg_model.get("lod") or ""))
    src, target = _frame(model, cfg_model, cfg_project)
    transform = None
    if not src.IsSame(target):
        transform = osr.CoordinateTransformation(src, target)

    def to_target(P):
        if transform is None:
            return P
        out = np.asarray(transform.TransformPoints(P[:, :2]), float)[:, :2]
        return np.c_[out, P[:, 2]]

    all_xy = [to_target(r[:1]) for b in model.buildings for p in b.parts for s in p.surfaces for r in s[:1]]
    lo = np.concatenate(all_xy).min(axis=0) if all_xy else np.zeros(3)
    step = vector.ORIGIN_STEP
    origin = (float(math.floor(lo[0] / step) * step), float(math.floor(lo[1] / step) * step))
    shift = np.array([origin[0], origin[1], 0.0])
    frame = Frame(crs_wkt=target.ExportToWkt(), crs_name=vector.crs_label(target), origin=origin,
                  epsg=vector._epsg(target))
    records, footprints, solids = [], [], {}
    for b in model.buildings:
        rec = FeatureRecord(source=path, fid=b.bid, attributes=dict(b.attributes))
        for m in b.missing:
            rec.repair(f"part {m}")
        parts, outlines, fell = [], [], False
        for part in b.parts:
            surfaces = [[to_target(np.asarray(r, float)) - shift for r in s] for s in part.surfaces]
            chk = check_part(surfaces, part.semantics, tol)
            for r in chk.repairs:
                rec.repair(f"part {part.oid}: {r}")
            geom = part_footprint(surfaces, part.semantics, tol)
            if chk.solid is None:
                z = np.concatenate([r[:, 2] for s in surfaces for r in s]) if surfaces else np.zeros(0)
                prisms = lod1_prism(geom, float(z.min()), float(z.max()), tol) if geom is not None and len(z) and \
                    z.max() - z.min() > tol.min_edge else []
                if not prisms:
                    rec.reasons.append(f"part {part.oid}: {chk.failure}; no LoD1 prism either (no footprint or "
                                       "height): left out")
                    continue
                fell = True
                rec.reasons.append(f"part {part.oid}: {chk.failure}: replaced by its LoD1 prism "
                                   f"({z.max() - z.min():.2f} m high)")
                for pr in prisms:
                    n = len(pr.vertices) // 2
                    parts.append((pr, np.arange(n, dtype=np.int64)))
            else:
                g = chk.ground
                if not len(g):  # no GroundSurface: its lowest points
                    zz = chk.solid.vertices[:, 2]
                    g = np.flatnonzero(zz <= zz.min() + 0.01).astype(np.int64)
                parts.append((chk.solid, g))
            if geom is not None:
                outlines.append(geom)
        if not parts:
            rec.reject("no part of the building has a usable solid or footprint"
                       if b.parts else "the building has no geometry of the LoD")
        elif fell:
            rec.status = FELL_BACK
        elif rec.status not in (REPAIRED, REJECTED):
            rec.status = USED
        records.append(rec)
        if rec.status == REJECTED:
            rec.geometry = None
            continue
        solids[b.bid] = parts
        fp_geom = shapely.union_all(outlines) if outlines else None
        for k, p in enumerate(getattr(fp_geom, "geoms", [fp_geom]) if fp_geom is not None else []):
            if p is None or p.geom_type != "Polygon" or p.is_empty:
                continue
            p = shapely.geometry.polygon.orient(p, 1.0)
            footprints.append(Footprint(fid=b.bid, building_id=b.bid, shell=np.asarray(p.exterior.coords)[:-1, :2],
                                        holes=[np.asarray(h.coords)[:-1, :2] for h in p.interiors],
                                        base=0.0, top=1.0, part=k))
    if not solids:
        raise CitySeamError(f"{path}: no building of the model is usable (see the report for why)")
    return ModelSet(frame=frame, footprints=footprints, records=records, source=path, source_crs=model.crs or
                    cfg_model.get("crs", ""), source_crs_wkt=src.ExportToWkt(), driver=model.format,
                    warnings=list(model.warnings), solids=solids, model_format=model.format)


def _clusters(mset: ModelSet, tol: Tolerances) -> list[list[str]]:
    """Building ids grouped where their footprints touch or overlap (within 10 grid steps)."""
    import shapely

    from cityseam.union.walk3d_general_shells import _UF

    bids = list(mset.solids)
    boxes = []
    for bid in bids:
        V = np.concatenate([p.vertices for p, _ in mset.solids[bid]])
        boxes.append(shapely.box(*V[:, :2].min(axis=0), *V[:, :2].max(axis=0)))
    tree = shapely.STRtree(boxes)
    a, b = tree.query(boxes, predicate="dwithin", distance=10 * tol.precision)
    uf = _UF(len(bids))
    for i, j in zip(a.tolist(), b.tolist()):
        if i < j:
            uf.union(i, j)
    groups: dict = {}
    for i in range(len(bids)):
        groups.setdefault(uf.find(i), []).append(bids[i])
    return list(groups.values())


def _placed(parts, base: float, tol: Tolerances):
    """The parts (polyhedron, ground vertices) shifted down by base (m), their ground vertices
    within GROUND_SNAP of the building's lowest moved to z = 0."""
    from cityseam.core.model import Polyhedron

    low = min(float(p.vertices[g, 2].min()) if len(g) else float(p.vertices[:, 2].min()) for p, g in parts)
    out = []
    for p, g in parts:
        V = np.asarray(p.vertices, float).copy()
        V[:, 2] -= base
        if len(g) and float(p.vertices[g, 2].min()) <= low + GROUND_SNAP:
            V[g, 2] = 0.0
        V[V[:, 2] < tol.precision, 2] = 0.0
        out.append(Polyhedron(vertices=V, faces=p.faces))
    return out


def unite_model(mset: ModelSet, tol: Tolerances, options: dict, progress=None,
                cancel=None) -> tuple[list[Building], dict]:
    """The model's buildings united per cluster of touching buildings (see the module docstring):
    (buildings, the report's "buildings" section, with the keys of cityseam.union.unite's)."""
    non_manifold = options.get("non_manifold", "bridge")
    width = options.get("bridge_width")
    rec_of = {r.fid: r for r in mset.records}
    buildings, failures, fallbacks = [], [], []
    groups = _clusters(mset, tol)
    for k, group in enumerate(groups):
        if cancel is not None:
            cancel.check()
        if progress is not None and k % 50 == 0:
            progress(f"union (walk, model): {k}/{len(groups)} clusters", k / max(len(groups), 1))
        got = _unite_group(mset, group, tol, non_manifold, width)
        if isinstance(got, str) and len(group) > 1:  # the cluster failed: each building on its own
            for b in group:
                rec_of[b].reasons.append(f"its cluster of {len(group)} touching buildings could not be united "
                                         f"({got}): united on its own")
            todo = [[b] for b in group]
        else:
            todo = [group]
            got = [got]
        if len(todo) > 1:
            got = [_unite_group(mset, g, tol, non_manifold, width) for g in todo]
        for g, r in zip(todo, got):
            bid = g[0] if len(g) == 1 else f"{g[0]}+{len(g) - 1}"
            if isinstance(r, str):  # LoD2 failed: the LoD1 prisms
                why = r
                r = _unite_group(mset, g, tol, non_manifold, width, prisms=True)
                if isinstance(r, str):
                    failures.append({"cluster": bid, "members": list(g), "reason": f"{why}; prisms: {r}"})
                    for b in g:
                        rec_of[b].reject(f"the union failed, of the LoD2 parts ({why}) and of the LoD1 prisms ({r})")
                    continue
                fallbacks.append({"cluster": bid, "engine": "walk3d_general (LoD1 prisms)", "reason": why})
                for b in g:
                    rec_of[b].reasons.append(f"union of the LoD2 parts failed ({why}): united as LoD1 prisms")
                    rec_of[b].status = FELL_BACK
                engine = "walk3d_general (LoD1 prisms)"
            else:
                engine = "walk3d_general"
            buildings.append(Building(bid=bid, members=list(g), polyhedra=r.polyhedra, volume=float(r.volume),
                                      area=float(r.area), engine=engine, bottom_outlines=list(r.bottom_outlines),
                                      notes=list(r.notes)))
    report = {"engine": "walk3d_general", "source": "model", "count": len(buildings), "clusters": len(groups),
              "failed_clusters": [f["cluster"] for f in failures], "failures": failures,
              "volume_m3": float(sum(b.volume for b in buildings)), "area_m2": float(sum(b.area for b in buildings)),
              "notes": [{"building": b.bid, "note": n} for b in buildings for n in b.notes],
              "solids": int(sum(len(b.polyhedra) for b in buildings)), "fallbacks": fallbacks}
    return buildings, report


def _unite_group(mset: ModelSet, group: list, tol: Tolerances, non_manifold: str, width, prisms: bool = False):
    """The walk's union of the buildings of group (their parts, or their LoD1 prisms), placed with
    the group's lowest ground point at z = 0; the reason (str) when the walk fails."""
    from cityseam.union import UnionFailed
    from cityseam.union.walk3d_general import unite_polyhedra_detail

    base = min(float(min(p.vertices[g, 2].min() if len(g) else p.vertices[:, 2].min() for p, g in mset.solids[b]))
               for b in group)
    if prisms:
        polys = [pr for b in group for pr in _prisms_of(mset.solids[b], base, tol)]
    else:
        polys = [poly for b in group for poly in _placed(mset.solids[b], base, tol)]
    conformed, counts = conform_parts(polys, tol)

    def walk(ps, nm):
        try:
            return unite_polyhedra_detail(ps, tol, nm, bridge_width=width)
        except UnionFailed as exc:
            return str(exc)

    res = walk(conformed, non_manifold)
    if isinstance(res, str) and non_manifold == "bridge" and "sloped edge" in res:
        res2 = walk(conformed, "separate")  # a bridge cannot be built along a sloped contact
        if not isinstance(res2, str):
            res2.notes.insert(0, f"non_manifold = 'bridge' failed ({res}): the contacts kept as separate shells")
            res = res2
    if isinstance(res, str) and any(counts.values()):
        res2 = walk(polys, non_manifold)  # the parts as they came
        res = res2 if not isinstance(res2, str) else res
    elif not isinstance(res, str) and any(counts.values()):
        res.notes.insert(0, "parts conformed before the union: " + ", ".join(
            f"{v} {k.replace('_', ' ')}" for k, v in counts.items() if v))
    return res


def _prisms_of(parts, base: float, tol: Tolerances):
    """The LoD1 prisms of parts (polyhedron, ground vertices) from z = 0 to their top - base."""
    import shapely

    out = []
    for p, _ in parts:
        from cityseam.union.solids import polyhedron_triangles

        T = polyhedron_triangles(p)
        V = p.vertices
        tris = [shapely.Polygon(V[t, :2]) for t in T]
        geom = shapely.union_all([t for t in tris if t.area > 0]).buffer(0)
        geom = shapely.set_precision(geom, tol.precision)
        out += lod1_prism(geom, 0.0, float(V[:, 2].max()) - base, tol)
    return out


__all__ = ["FELL_BACK", "ModelSet", "load_model", "unite_model"]
_ = REJECTED  # re-exported statuses: USED, REPAIRED, REJECTED, FELL_BACK
