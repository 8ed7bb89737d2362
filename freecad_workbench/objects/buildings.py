"""Buildings: extrude the footprints and unite touching ones (pipeline.stage_buildings).

Shape: a compound of real Part solids, one per building (cluster) piece, usable by Part tools
(Part > Compound > Explode compound gives the individual solids).
"""

from . import base


def building_solids(buildings) -> list:
    """Part solids of the buildings: the OCC engine's own shape, else built from the polyhedra."""
    from cityseam.union import solids

    out = []
    for b in buildings:
        if b.shape is not None:
            out.extend(b.shape.Solids if b.shape.ShapeType == "Compound" else [b.shape])
        else:
            out.extend(solids.polyhedron_to_solid(p) for p in b.polyhedra)
    return out


class BuildingsProxy(base.StageProxy):
    Type = "CitySeam::Buildings"
    NOUN = "buildings"
    SECTIONS = ("buildings",)
    READS = ("project", "buildings")
    LINKS = (("Footprints", "the validated footprints to extrude and unite", True),)
    OUTPUTS = (
        ("App::PropertyInteger", "Count", "number of buildings (united clusters and isolated ones)"),
        ("App::PropertyInteger", "Clusters", "clusters of touching footprints that were united"),
        ("App::PropertyInteger", "FailedClusters", "clusters the engine could not unite (kept separate)"),
        ("App::PropertyFloat", "Volume", "total building volume (m^3)"),
    )

    def compute(self, cfg, tol, inputs, progress, cancel):
        (fset,) = inputs
        buildings, rep = base.stage_function("stage_buildings")(cfg, fset, tol, progress, cancel)
        return {"fset": fset, "buildings": buildings, "report": rep}

    def prepare(self, result):
        import Part

        solids = building_solids(result["buildings"])
        return base.to_model(Part.Compound(solids)) if solids else Part.Shape()

    def apply(self, obj, result):
        rep = result["report"] or {}
        obj.Shape = self.display(result)
        obj.Count = len(result["buildings"])
        for prop, key in (("Clusters", "clusters"), ("FailedClusters", "failed_clusters")):
            value = rep.get(key)
            if isinstance(value, list):
                value = len(value)
            if isinstance(value, int):
                setattr(obj, prop, value)
        obj.Volume = float(rep.get("volume_m3", sum(b.volume for b in result["buildings"])))
        base.set_report(obj, rep)


def make_buildings(doc, footprints, engine: str = "", seed=None, name: str = "Buildings"):
    """A Buildings object fed by ``footprints``; ``engine`` overrides [buildings] engine."""
    obj = doc.addObject("Part::FeaturePython", name)
    BuildingsProxy(obj, seed)
    obj.Footprints = footprints
    if engine:
        obj.Engine = engine
    base.add_to_site(obj, base.find_site(footprints))
    base.attach_view_provider(obj, "buildings")
    base.hide(footprints)
    return obj
