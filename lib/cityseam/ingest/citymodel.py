"""3D city models in: CityJSON (0.8 to 2.0) and CityGML (1.0, 2.0), LoD1 and LoD2 buildings.

:func:`read_city_model` gives every Building with its BuildingParts, each part's surfaces of the
chosen LoD as 3D rings in the model's CRS, with their semantic type (RoofSurface, WallSurface,
GroundSurface, ...), plus the CRS and the terrain TIN when the model has one. Nothing is checked
or repaired here: that is :mod:`cityseam.models` (one FeatureRecord per building).

Readers: CityJSON with :mod:`json` (the format is small: ``vertices`` integers scaled by
``transform``, ``CityObjects`` with ``geometry`` boundaries per LoD; cjio would add a dependency for
what is a few dozen lines, and its upgrade path is the same small rewrite done here on read);
CityJSON 0.8 and 0.9 (``"parent"``/``"parents"``, numeric ``lod``, ``metadata.referenceSystem``
or ``metadata.crs.epsg``) are read as 1.x. CityGML with lxml (already a dependency): the polygons
are found by ``gml:id`` (xlink:href) or inline, a ``lodNSolid`` / ``lodNMultiSurface`` of each
bldg:Building / bldg:BuildingPart, else the ``lodNMultiSurface`` of its boundedBy surfaces (whose
element names give the semantics). GDAL's GML driver flattens the building / part structure and
the semantics, so it is not used.

Shapes: rings (n,3) float64 in the model's CRS (metres), open (first vertex not repeated).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.model import CitySeamError

SEMANTIC_TYPES = ("RoofSurface", "WallSurface", "GroundSurface", "OuterCeilingSurface", "OuterFloorSurface",
                  "ClosureSurface")


@dataclass
class ModelPart:
    """One Building or BuildingPart's geometry of one LoD.

    surfaces: per surface, its rings (outer first, then holes), each (n,3) float64 open, CRS metres.
    semantics: per surface, its type (one of SEMANTIC_TYPES) or "" when the model gives none.
    kind: "Solid" (the surfaces claim to bound a volume) or "MultiSurface" (they may not).
    """

    oid: str
    building: str
    lod: str
    kind: str
    surfaces: list[list[np.ndarray]]
    semantics: list[str]
    attributes: dict = field(default_factory=dict)


@dataclass
class ModelBuilding:
    """A Building: its own geometry and its parts' (parts without geometry of the LoD are listed in
    ``missing``, with the LoDs they do have)."""

    bid: str
    parts: list[ModelPart]
    attributes: dict = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)


@dataclass
class CityModel:
    """What :func:`read_city_model` read. crs: the CRS text (e.g. "EPSG:7415") or "" when the file
    declares none; terrain: (vertices (n,3), triangles (m,3) int64) of a TIN relief in the CRS, or None."""

    path: str
    format: str  # "CityJSON 0.8", "CityGML 2.0", ...
    crs: str
    buildings: list[ModelBuilding]
    lods: list[str]
    terrain: Optional[tuple] = None
    warnings: list[str] = field(default_factory=list)


def read_city_model(path: str, lod: str = "") -> CityModel:
    """Read a CityJSON (.json) or CityGML (.gml, .xml) file's buildings at ``lod`` ("" = the
    highest each object has; "2" also takes "2.x"; a LoD an object lacks gives its highest, noted
    in ModelBuilding.missing). Raises CitySeamError naming the file and the problem."""
    if not os.path.isfile(path):
        raise CitySeamError(f"[model] path = {path!r}: not a file")
    with open(path, "rb") as f:
        head = f.read(4096).lstrip()
    if head.startswith(b"{"):
        return _read_cityjson(path, lod)
    if head.startswith(b"<"):
        return _read_citygml(path, lod)
    raise CitySeamError(f"{path}: neither CityJSON (a JSON object) nor CityGML (XML)")


# ---- LoD choice ---------------------------------------------------------------------------------

def _lod_key(lod: str) -> tuple:
    try:
        return tuple(int(p) for p in str(lod).split("."))
    except ValueError:
        return (-1,)


def _choose(geoms: list, wanted: str):
    """The geometry of ``geoms`` (dicts with "lod") at the wanted LoD, else the highest; and
    whether it is the wanted one."""
    if not geoms:
        return None, False
    if wanted:
        exact = [g for g in geoms if str(g["lod"]) == wanted]
        if not exact and "." not in wanted:
            exact = [g for g in geoms if str(g["lod"]).split(".")[0] == wanted]
        if exact:
            return max(exact, key=lambda g: _lod_key(g["lod"])), True
    return max(geoms, key=lambda g: _lod_key(g["lod"])), not wanted


# ---- CityJSON -----------------------------------------------------------------------------------

def _cityjson_crs(doc: dict) -> str:
    md = doc.get("metadata") or {}
    ref = md.get("referenceSystem") or ""
    if not ref and isinstance(md.get("crs"), dict) and md["crs"].get("epsg"):  # 0.x
        ref = f"EPSG:{int(md['crs']['epsg'])}"
    if isinstance(ref, str) and "EPSG" in ref.upper():  # urn:ogc:def:crs:EPSG::7415, https://www.opengis.net/def/crs/EPSG/0/7415
        code = ref.replace("::", ":").replace("/", ":").rstrip(":").split(":")[-1]
        if code.isdigit():
            return f"EPSG:{code}"
    return ref if isinstance(ref, str) else ""


def _read_cityjson(path: str, lod: str) -> CityModel:
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (ValueError, UnicodeDecodeError) as exc:
        raise CitySeamError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("type") != "CityJSON":
        raise CitySeamError(f"{path}: not a CityJSON file (no \"type\": \"CityJSON\")")
    version = str(doc.get("version", ""))
    major = _lod_key(version)
    if major < (0, 8) or major >= (3,):
        raise CitySeamError(f"{path}: CityJSON version {version!r} is not read (0.8 to 2.0 are); "
                            f"upgrade it with `cjio {os.path.basename(path)} upgrade save out.city.json`")
    warnings = []
    if major < (1,):
        warnings.append(f"CityJSON {version} upgraded on read (parents, lod and CRS as in 1.x)")
    try:
        V = np.asarray(doc["vertices"], dtype=np.float64).reshape(-1, 3)
    except (KeyError, ValueError, TypeError) as exc:
        raise CitySeamError(f"{path}: \"vertices\" is not a list of [x, y, z]: {exc}") from None
    tr = doc.get("transform")
    if tr:
        V = V * np.asarray(tr.get("scale", [1, 1, 1]), float) + np.asarray(tr.get("translate", [0, 0, 0]), float)
    objects = doc.get("CityObjects")
    if not isinstance(objects, dict):
        raise CitySeamError(f"{path}: no \"CityObjects\" object")
    lods, buildings, terrain = set(), [], None

    def parents_of(obj):
        p = obj.get("parents", obj.get("parent"))  # 0.8 wrote "parent"
        return [p] if isinstance(p, str) else list(p or [])

    def part_of(oid, obj, bid):
        geoms = [g for g in obj.get("geometry", []) or [] if g.get("type") in
                 ("Solid", "MultiSurface", "CompositeSurface", "CompositeSolid", "MultiSolid")]
        for g in geoms:
            lods.add(str(g.get("lod")))
        g, ok = _choose(geoms, lod)
        if g is None:
            return None, [str(x.get("lod")) for x in obj.get("geometry", []) or []]
        try:
            surfaces, sem = _cityjson_surfaces(g, V)
        except (IndexError, TypeError, ValueError) as exc:
            raise CitySeamError(f"{path}: CityObject {oid!r}: bad geometry boundaries ({exc})") from None
        kind = "Solid" if g["type"] in ("Solid", "CompositeSolid", "MultiSolid") else "MultiSurface"
        return ModelPart(oid, bid, str(g.get("lod")), kind, surfaces, sem, dict(obj.get("attributes") or {})), \
            (None if ok else f"LoD {lod} absent, LoD {g.get('lod')} used")

    for oid, obj in objects.items():
        t = obj.get("type")
        if t == "TINRelief" and terrain is None:
            terrain = _cityjson_tin(obj, V)
        if t != "Building" or parents_of(obj):
            continue
        mb = ModelBuilding(oid, [], dict(obj.get("attributes") or {}))
        todo = [oid] + [c for c in obj.get("children", []) or []]
        seen = set()
        while todo:
            cid = todo.pop(0)
            if cid in seen or cid not in objects:
                if cid not in objects:
                    mb.missing.append(f"{cid}: listed as a child but not in the file")
                continue
            seen.add(cid)
            child = objects[cid]
            if cid != oid:
                todo += [c for c in child.get("children", []) or []]
                if child.get("type") != "BuildingPart":
                    continue  # installations, rooms: not part of the outer volume
            part, note = part_of(cid, child, oid)
            if part is not None:
                mb.parts.append(part)
                if note:
                    mb.missing.append(f"{cid}: {note}")
            elif cid != oid or not child.get("children"):
                mb.missing.append(f"{cid}: no geometry of LoD {lod or 'any'} (it has {sorted(set(note)) or 'none'})")
        buildings.append(mb)
    if not buildings:
        raise CitySeamError(f"{path}: no Building in CityObjects")
    return CityModel(path, f"CityJSON {version}", _cityjson_crs(doc), buildings,
                     sorted(lods, key=_lod_key), terrain, warnings)


def _cityjson_surfaces(g: dict, V: np.ndarray) -> tuple[list, list]:
    """Surfaces (rings as (n,3) arrays) and semantic types of one CityJSON geometry (exterior shells
    only: inner shells of a Solid are voids, left out)."""
    t, b = g["type"], g["boundaries"]
    sem = g.get("semantics") or {}
    names = [s.get("type", "") for s in sem.get("surfaces", [])]
    values = sem.get("values")
    if t in ("MultiSurface", "CompositeSurface"):
        shells, vals = [b], [values]
    elif t == "Solid":
        shells, vals = b[:1], [values[0] if values else None]
    else:  # CompositeSolid, MultiSolid: every solid's exterior shell
        shells = [solid[0] for solid in b]
        vals = [v[0] if v else None for v in values] if values else [None] * len(shells)
    surfaces, types = [], []
    for shell, sv in zip(shells, vals):
        for k, surf in enumerate(shell):
            surfaces.append([V[np.asarray(ring, dtype=np.int64)] for ring in surf])
            idx = sv[k] if sv is not None and k < len(sv) else None
            types.append(names[idx] if idx is not None and idx < len(names) else "")
    return surfaces, types


def _cityjson_tin(obj: dict, V: np.ndarray):
    tris = []
    for g in obj.get("geometry", []) or []:
        if g.get("type") in ("CompositeSurface", "MultiSurface"):
            tris += [surf[0] for surf in g["boundaries"] if len(surf[0]) == 3]
    if not tris:
        return None
    F = np.asarray(tris, dtype=np.int64)
    used, inv = np.unique(F, return_inverse=True)
    return V[used], inv.reshape(-1, 3)


# ---- CityGML ------------------------------------------------------------------------------------

_GML = "http://www.opengis.net/gml"
_XLINK = "{http://www.w3.org/1999/xlink}href"


def _read_citygml(path: str, lod: str) -> CityModel:
    from lxml import etree

    try:
        tree = etree.parse(path, etree.XMLParser(huge_tree=True, remove_comments=True))
    except (etree.XMLSyntaxError, OSError) as exc:
        raise CitySeamError(f"{path}: not readable XML: {exc}") from None
    root = tree.getroot()
    ns_city = etree.QName(root).namespace or ""
    if "citygml" not in ns_city:
        raise CitySeamError(f"{path}: the root element is not a CityGML CityModel ({root.tag})")
    version = "2.0" if ns_city.endswith("/2.0") else "1.0" if ns_city.endswith("/1.0") else "?"
    bldg = f"http://www.opengis.net/citygml/building/{version}"
    gml_id = f"{{{_GML}}}id"
    polys = {}
    for el in root.iter(f"{{{_GML}}}Polygon", f"{{{_GML}}}CompositeSurface", f"{{{_GML}}}MultiSurface",
                        f"{{{_GML}}}OrientableSurface"):
        if el.get(gml_id):
            polys[el.get(gml_id)] = el
    # the semantic type of each polygon found under a boundedBy surface
    sem_of = {}
    for t in SEMANTIC_TYPES:
        for surf in root.iter(f"{{{bldg}}}{t}"):
            for p in surf.iter(f"{{{_GML}}}Polygon"):
                sem_of[p] = t
    crs = ""
    for el in root.iter():
        s = el.get("srsName") if isinstance(el.tag, str) else None
        if s:
            crs = s
            break
    if crs:
        code = crs.replace("::", ":").rstrip(":").split(":")[-1]
        crs = f"EPSG:{code}" if "EPSG" in crs.upper() and code.isdigit() else crs
    lods = set()
    buildings = []
    for b in root.iter(f"{{{bldg}}}Building"):
        if any(a.tag == f"{{{bldg}}}Building" for a in b.iterancestors()):
            continue
        bid = b.get(gml_id) or f"building{len(buildings)}"
        mb = ModelBuilding(bid, [])
        for obj in [b] + list(b.iter(f"{{{bldg}}}BuildingPart")):
            oid = obj.get(gml_id) or f"{bid}/part{len(mb.parts)}"
            geoms = _gml_geometries(obj, bldg)
            for g in geoms:
                lods.add(g["lod"])
            g, ok = _choose(geoms, lod)
            if g is None:
                if obj is not b or not list(b.iter(f"{{{bldg}}}BuildingPart")):
                    mb.missing.append(f"{oid}: no LoD1/LoD2 geometry")
                continue
            surfaces, sem = [], []
            for p in _gml_polygons(g["el"], polys):
                rings = _gml_rings(p, path, oid)
                if rings:
                    surfaces.append(rings)
                    sem.append(g.get("sem") or sem_of.get(p, ""))
            mb.parts.append(ModelPart(oid, bid, g["lod"], g["kind"], surfaces, sem))
            if not ok:
                mb.missing.append(f"{oid}: LoD {lod} absent, LoD {g['lod']} used")
        buildings.append(mb)
    if not buildings:
        raise CitySeamError(f"{path}: no bldg:Building (CityGML {version})")
    return CityModel(path, f"CityGML {version}", crs, buildings, sorted(lods, key=_lod_key))


def _gml_geometries(obj, bldg: str) -> list[dict]:
    """The object's own LoD geometries (not its parts'): [{"lod", "kind", "el", "sem"}]."""
    out = []
    for child in obj:
        if not isinstance(child.tag, str) or not child.tag.startswith(f"{{{bldg}}}lod"):
            continue
        local = child.tag.split("}")[1]
        for n, kind in (("Solid", "Solid"), ("MultiSurface", "MultiSurface")):
            if local.endswith(n) and local[3:4].isdigit():
                out.append({"lod": local[3], "kind": kind, "el": child})
    if not any(g["lod"] == "2" for g in out):  # LoD2 given only through the boundedBy surfaces
        bounded = [s for bb in obj.findall(f"{{{bldg}}}boundedBy") for s in bb]
        for s in bounded:
            for ms in s.findall(f"{{{bldg}}}lod2MultiSurface"):
                out.append({"lod": "2", "kind": "MultiSurface", "el": ms, "sem": etree_local(s)})
        if bounded and any(g.get("sem") for g in out):
            # one geometry of all of them
            parts = [g for g in out if g.get("sem")]
            out = [g for g in out if not g.get("sem")] + [{"lod": "2", "kind": "MultiSurface", "el": parts,
                                                           "sem": None}]
    return out


def etree_local(el) -> str:
    return el.tag.split("}")[1] if "}" in el.tag else el.tag


def _gml_polygons(el, polys: dict) -> list:
    """The gml:Polygon elements under el (a list of elements: each), following xlink:href."""
    if isinstance(el, list):
        return [p for e in el for p in _gml_polygons(e["el"], polys)]
    out = []
    stack = [el]
    while stack:
        e = stack.pop()
        href = e.get(_XLINK)
        if href:
            ref = polys.get(href.lstrip("#"))
            if ref is not None:
                stack.append(ref)
            continue
        if e.tag == f"{{{_GML}}}Polygon":
            out.append(e)
            continue
        if e.tag == f"{{{_GML}}}interior" and e.getparent().tag != f"{{{_GML}}}Polygon":
            continue  # a Solid's inner shells: voids
        stack += list(reversed([c for c in e if isinstance(c.tag, str)]))
    return out


def _gml_rings(poly, path: str, oid: str) -> list[np.ndarray]:
    rings = []
    for which in ("exterior", "interior"):
        for r in poly.findall(f"{{{_GML}}}{which}"):
            ring = r.find(f"{{{_GML}}}LinearRing")
            if ring is None:
                continue
            pl = ring.find(f"{{{_GML}}}posList")
            try:
                if pl is not None:
                    dim = int(pl.get("srsDimension", "3"))
                    xyz = np.array(pl.text.split(), dtype=float).reshape(-1, dim)
                else:
                    xyz = np.array([p.text.split() for p in ring.findall(f"{{{_GML}}}pos")], dtype=float)
            except (ValueError, AttributeError) as exc:
                raise CitySeamError(f"{path}: {oid}: a ring's coordinates are not numbers ({exc})") from None
            if xyz.ndim != 2 or xyz.shape[1] != 3:
                raise CitySeamError(f"{path}: {oid}: a ring without 3D coordinates")
            if len(xyz) > 1 and np.array_equal(xyz[0], xyz[-1]):
                xyz = xyz[:-1]
            rings.append(xyz)
    return rings
