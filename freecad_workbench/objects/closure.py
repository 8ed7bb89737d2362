"""Closed domain: the seamless surface closed with inlet, outlet, sides and top (pipeline.stage_close).

Mesh: the closed boundary of the fluid volume, faces coloured by patch.
"""
from . import base, meshutil


class ClosureProxy(base.StageProxy):
    Type = "CitySeam::Closure"
    NOUN = "closure"
    READS = ("project", "domain", "mesh")
    LINKS = (("Surface", "the seamless terrain-and-buildings surface", True),
             ("Domain", "the CFD domain whose sides and top close it", True))
    OUTPUTS = meshutil.MESH_OUTPUTS + (
        ("App::PropertyFloat", "FluidVolume", "enclosed volume (m^3)"),)

    def compute(self, cfg, tol, inputs, progress, cancel):
        sres, spec = inputs
        return base.stage_function("stage_close")(cfg, sres["surface"], spec, tol)

    def prepare(self, closed):
        return meshutil.prepare_surface(closed)

    def apply(self, obj, closed):
        facts = meshutil.apply_surface(obj, closed, self.display(closed))
        obj.FluidVolume = float(facts.get("volume_m3", 0.0))
        base.set_report(obj, facts)


def make_closure(doc, surface, domain, name: str = "ClosedDomain"):
    """The closed domain boundary made from ``surface`` and ``domain``."""
    obj = doc.addObject("Mesh::FeaturePython", name)
    ClosureProxy(obj)
    obj.Surface = surface
    obj.Domain = domain
    obj.Label = "Closed domain"
    base.add_to_site(obj, base.find_site(surface))
    base.attach_view_provider(obj, "closure")
    base.hide(surface, domain)
    return obj
