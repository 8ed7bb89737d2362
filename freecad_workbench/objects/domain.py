"""CFD domain: size the computational domain around the buildings (pipeline.stage_domain).

Shape: the domain as a prism from z = 0 (the buildings' ground, like the Buildings solids) to
H + the top clearance, shown as a wireframe; the closed domain has the real, terrain-following one.
"""
import FreeCAD

from . import base


def domain_shape(spec):
    """A Part solid: the domain boundary (local frame) extruded to its top height (m)."""
    import Part

    pts = [FreeCAD.Vector(float(x), float(y), 0.0) for x, y in spec.boundary[:, :2]]
    face = Part.Face(Part.makePolygon(pts + [pts[0]]))
    top = spec.z_top if spec.z_top is not None else spec.H + spec.top_clearance
    return face.extrude(FreeCAD.Vector(0, 0, float(top)))


class DomainProxy(base.StageProxy):
    Type = "CitySeam::Domain"
    NOUN = "domain"
    SECTIONS = ("domain",)
    READS = ("domain",)
    NEEDS_RESULT = False  # None is a valid result: the domain is disabled
    LINKS = (("Buildings", "the buildings the domain is sized for", True),)
    OUTPUTS = (
        ("App::PropertyFloat", "BuildingHeight", "H: the tallest building (m), the unit of the distances"),
        ("App::PropertyFloat", "Blockage", "final blockage ratio (frontal area / inlet area)"),
        ("App::PropertyFloat", "Area", "plan area of the domain (m^2)"),
    )

    def compute(self, cfg, tol, inputs, progress, cancel):
        (bres,) = inputs
        return base.stage_function("stage_domain")(cfg, bres["buildings"])

    def prepare(self, spec):
        return base.to_model(domain_shape(spec)) if spec is not None else None

    def apply(self, obj, spec):
        import Part

        if spec is None:
            obj.Shape = Part.Shape()
            base.set_report(obj, {"enabled": False})
            return
        obj.Shape = self.display(spec)
        obj.BuildingHeight = float(spec.H)
        obj.Blockage = float(spec.blockage.get("final", 0.0))
        obj.Area = float(spec.footprint_area)
        base.set_report(obj, spec.report())


def make_domain(doc, buildings, wind_from=None, seed=None, name: str = "Domain"):
    """A Domain object sized around ``buildings``; ``wind_from`` (degrees) overrides the seed."""
    obj = doc.addObject("Part::FeaturePython", name)
    DomainProxy(obj, seed)
    obj.Buildings = buildings
    if wind_from is not None:
        obj.WindFrom = float(wind_from)
    base.add_to_site(obj, base.find_site(buildings))
    base.attach_view_provider(obj, "domain")
    return obj
