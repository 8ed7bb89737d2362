"""Seamless surface: terrain (flat or from a DEM) stitched to the buildings (pipeline.stage_surface).

Owns the [terrain] settings (Import terrain sets its DEM). Mesh: one watertight-along-the-
buildings triangulated surface, faces coloured by patch (ground, buildings).
"""

from . import base, meshutil


class SurfaceProxy(base.StageProxy):
    Type = "CitySeam::Surface"
    NOUN = "surface"
    SECTIONS = ("terrain",)
    READS = ("project", "footprints", "terrain")
    LINKS = (("Buildings", "the buildings to stitch into the terrain", True),
             ("Domain", "the CFD domain that sets the terrain extent (empty: buildings + margin)", False))
    OUTPUTS = meshutil.MESH_OUTPUTS

    def compute(self, cfg, tol, inputs, progress, cancel):
        bres, spec = inputs
        ground, surface, rep = base.stage_function("stage_surface")(
            cfg, bres["fset"], bres["buildings"], spec, tol, progress, cancel)
        return {"ground": ground, "surface": surface, "report": rep, "spec": spec}

    def prepare(self, result):
        return meshutil.prepare_surface(result["surface"])

    def apply(self, obj, result):
        facts = meshutil.apply_surface(obj, result["surface"], self.display(result))
        rep = dict(result["report"] or {})
        rep.setdefault("mesh", facts)
        base.set_report(obj, rep)


def make_surface(doc, buildings, domain=None, dem: str = "", seed=None, name: str = "Surface"):
    """A seamless Surface over ``buildings`` (extent from ``domain`` if given); ``dem`` overrides the seed."""
    obj = doc.addObject("Mesh::FeaturePython", name)
    SurfaceProxy(obj, seed)
    obj.Buildings = buildings
    if domain is not None:
        obj.Domain = domain
    if dem:
        obj.Dem = dem
    base.add_to_site(obj, base.find_site(buildings))
    base.attach_view_provider(obj, "surface")
    base.hide(buildings, getattr(buildings, "Footprints", None))  # the surface holds the buildings, on the terrain
    return obj
