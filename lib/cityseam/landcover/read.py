"""Reading the [landcover] classes: each class's polygons from its layer and attribute filter,
in the local frame, one record per feature (as footprints are accounted for)."""
from __future__ import annotations

from dataclasses import dataclass, field

from cityseam.core.model import CitySeamError, Frame


@dataclass
class LandClass:
    """One [[landcover.classes]] entry and its polygons: name, z0 (m), flatten, level, canopy ({} or
    height, base, leaf_area_density, drag); polys: [(feature id, shapely (Multi)Polygon, local frame)]."""

    name: str
    z0: float
    flatten: bool = False
    canopy: dict = field(default_factory=dict)
    polys: list = field(default_factory=list)
    level: list = field(default_factory=list)  # with flatten: [z] (m), or [] = the lowest ground over it

    @property
    def patch(self) -> str:
        return f"terrain_{self.name}"


@dataclass
class LandCover:
    """The classes in priority order (first wins where they overlap), the default class's name,
    the snap tolerance (m, 0 = automatic), and one record per feature read: {"class", "id",
    "status" (used | clipped | merged | rejected), "reasons"} (filled by :func:`class_regions`)."""

    classes: list
    default_class: str = "default"
    snap: float = 0.0
    source: str = ""
    records: list = field(default_factory=list)

    def summary(self) -> dict:
        """The report's "landcover" section: counts by status and class, and every record."""
        from collections import Counter

        st = Counter(r["status"] for r in self.records)
        return {"source": self.source, "default_class": self.default_class, "input": len(self.records),
                **{k: st.get(k, 0) for k in ("used", "clipped", "merged", "rejected")},
                "classes": {c.name: {"patch": c.patch, "z0": c.z0, "polygons": len(c.polys)} for c in self.classes},
                "features": list(self.records)}


def read_landcover(cfg_lc: dict, frame: Frame) -> LandCover:
    """The [landcover] classes' polygons in the local frame of ``frame`` (reprojected from the
    source's CRS, or [landcover] crs when it has none). Raises CitySeamError naming the file, layer
    and class for an unreadable source, an unknown layer, a bad where filter or a missing CRS.
    Features without a polygon are recorded as rejected with the reason."""
    import shapely
    from osgeo import ogr, osr

    ogr.UseExceptions()
    path = cfg_lc["path"]
    try:
        ds = ogr.Open(path)
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: cannot read the land-cover source: {exc}") from None
    if ds is None:
        raise CitySeamError(f"{path}: cannot read the land-cover source")
    dst = osr.SpatialReference()
    dst.ImportFromWkt(frame.crs_wkt)
    dst.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    ox, oy = frame.origin
    lc = LandCover(classes=[], default_class=cfg_lc.get("default_class") or "default",
                   snap=float(cfg_lc.get("snap", 0.0) or 0.0), source=path)
    for c in cfg_lc.get("classes") or []:
        where = f"{path}: [[landcover.classes]] {c['name']!r}"
        layer = ds.GetLayerByName(c["layer"]) if c.get("layer") else ds.GetLayer(0)
        if layer is None:
            names = [ds.GetLayer(i).GetName() for i in range(ds.GetLayerCount())]
            raise CitySeamError(f"{where}: no layer {c.get('layer')!r}; the source has {names}")
        if c.get("where"):
            try:
                layer.SetAttributeFilter(c["where"])
            except RuntimeError as exc:
                raise CitySeamError(f"{where}: where = {c['where']!r}: not a valid OGR SQL filter: {exc}") from None
        else:
            layer.SetAttributeFilter(None)
        src = layer.GetSpatialRef()
        if cfg_lc.get("crs"):
            src = osr.SpatialReference()
            if src.SetFromUserInput(cfg_lc["crs"]) != 0:
                raise CitySeamError(f"{path}: [landcover] crs = {cfg_lc['crs']!r}: not a CRS")
        if src is None:
            raise CitySeamError(f"{where}: layer {layer.GetName()!r} has no CRS; set [landcover] crs")
        src.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
        ct = None if src.IsSame(dst) else osr.CoordinateTransformation(src, dst)
        lclass = LandClass(c["name"], float(c["z0"]), bool(c.get("flatten")), dict(c.get("canopy") or {}),
                           level=[float(v) for v in c.get("level") or []])
        layer.ResetReading()
        for feat in layer:
            fid = f"{layer.GetName()}:{feat.GetFID()}"
            rec = {"class": c["name"], "id": fid, "status": "used", "reasons": []}
            lc.records.append(rec)
            g = feat.GetGeometryRef()
            if g is None:
                rec.update(status="rejected", reasons=["no geometry"])
                continue
            g = g.Clone()
            if ct is not None:
                g.Transform(ct)
            geom = shapely.from_wkb(bytes(g.ExportToIsoWkb()))
            geom = shapely.affinity.translate(shapely.force_2d(geom), -ox, -oy)
            if not geom.is_valid:
                geom = shapely.make_valid(geom)
                rec["reasons"].append("invalid polygon made valid")
            geom = _polygonal(geom)
            if geom.is_empty:
                rec.update(status="rejected", reasons=rec["reasons"] + ["not a polygon (no area)"])
                continue
            rec["_geom"] = geom
            lclass.polys.append((fid, geom))
        lc.classes.append(lclass)
    return lc


def _polygonal(geom):
    """The polygonal part of a geometry (a collection's polygons), possibly empty."""
    import shapely

    if geom.geom_type in ("Polygon", "MultiPolygon"):
        return geom
    parts = [g for g in getattr(geom, "geoms", []) if g.geom_type in ("Polygon", "MultiPolygon")]
    return shapely.union_all(parts) if parts else shapely.Polygon()
