"""Footprints: read, reproject, validate and repair the footprint file (pipeline.stage_footprints).

Shape: the used footprints as planar faces (with courtyards) at z = 0 in the local frame
(scaled to FreeCAD's millimetres, see base.MODEL_SCALE).
"""
import FreeCAD

from . import base


def footprint_faces(fset):
    """Part faces of the used footprints (local frame, z = 0): one face per polygon part."""
    import Part

    faces = []
    for fp in fset.footprints:
        wires = []
        for ring in [fp.shell] + list(fp.holes):
            pts = [FreeCAD.Vector(float(x), float(y), 0.0) for x, y in ring[:, :2]]
            wires.append(Part.makePolygon(pts + [pts[0]]))
        try:
            faces.append(Part.Face(wires) if len(wires) > 1 else Part.Face(wires[0]))
        except Part.OCCError:
            faces.append(Part.Compound(wires))
    return faces


class FootprintsProxy(base.StageProxy):
    Type = "CitySeam::Footprints"
    NOUN = "footprints"
    SECTIONS = ("footprints",)
    READS = ("project", "footprints")
    LINKS = (("Site", "the site (its [project] precision and CRS apply)", True),)
    OUTPUTS = (
        ("App::PropertyInteger", "Input", "features read from the file"),
        ("App::PropertyInteger", "Used", "features used unchanged"),
        ("App::PropertyInteger", "Repaired", "features repaired (see the report for what changed)"),
        ("App::PropertyInteger", "Rejected", "features rejected (see the report for why)"),
        ("App::PropertyVector", "Origin", "local origin shift: CRS coordinates (m) of the model's 0,0"),
        ("App::PropertyString", "TargetCrs", "the projected CRS the model is in"),
    )

    def declare_properties(self, obj, seed=None):
        super().declare_properties(obj, seed)
        base.declare(obj, "App::PropertyString", "FeatureReport", base.STATUS_GROUP,
                     "repaired and rejected features (JSON list: id, status, reasons)", hidden=True)

    def compute(self, cfg, tol, inputs, progress, cancel):
        return base.stage_function("stage_footprints")(cfg, tol, progress)

    def prepare(self, fset):
        import Part

        faces = footprint_faces(fset)
        return base.to_model(Part.Compound(faces)) if faces else Part.Shape()

    def apply(self, obj, fset):
        summary = fset.summary()
        obj.Shape = self.display(fset)
        for name in ("Input", "Used", "Repaired", "Rejected"):
            value = summary.get(name.lower())
            if isinstance(value, int):
                setattr(obj, name, value)
        frame = fset.frame
        obj.Origin = FreeCAD.Vector(float(frame.origin[0]), float(frame.origin[1]), 0.0)
        obj.TargetCrs = str(frame.crs_name)
        base.set_report(obj, {k: v for k, v in summary.items() if k != "features"})
        records = [r.to_dict() for r in fset.records if r.status != "used"]
        base.set_report_attr(obj, "FeatureReport", records)


def make_footprints(doc, site, path: str = "", seed=None, name: str = "Footprints"):
    """A Footprints object in ``site``; ``path`` overrides [footprints] path of the seed."""
    obj = doc.addObject("Part::FeaturePython", name)
    FootprintsProxy(obj, seed)
    obj.Site = site
    if path:
        obj.Path = path
    base.add_to_site(obj, site)
    base.attach_view_provider(obj, "footprints")
    return obj
