"""The CitySeam site: the root of a site's stage objects, holding its [project]/[output] settings.

Not a document group (the stages link to it, a group would link back: a cycle); the tree shows
the stages under it through the view provider's claimChildren.
"""
import FreeCAD

from cityseam import config as cs_config

from . import base


class SiteProxy(base.StageProxy):
    Type = "CitySeam::Site"
    NOUN = "site"
    SECTIONS = ("project", "output")
    NEEDS_RESULT = False
    HAS_STAGE = False

    def declare_properties(self, obj, seed=None):
        base.declare(obj, "App::PropertyFile", "ConfigFile", "Site",
                     "the TOML config this site was made from (relative paths are relative to it); "
                     "the properties of the site's objects override it")
        super().declare_properties(obj, seed)

    def compute(self, cfg, tol, inputs, progress, cancel):
        return None

    def execute(self, obj):
        obj.Status = "ok"


def make_site(doc=None, config_path: str = "", name: str = "Site", seed=None):
    """A new, empty site group (see :func:`load_site` to make one from a config file)."""
    doc = doc or FreeCAD.ActiveDocument or FreeCAD.newDocument("CitySeam")
    obj = doc.addObject("App::FeaturePython", name)
    SiteProxy(obj, seed)
    if config_path:
        obj.ConfigFile = config_path
    base.attach_view_provider(obj, "site")
    return obj


def load_site(doc=None, config_path: str = "", stages=("footprints", "buildings", "domain", "surface",
                                                       "closure", "volume_mesh", "export")):
    """A site with one object per stage, every property taken from the validated config file.

    ``stages``: which stage objects to create, in pipeline order (a stage needs the ones before it;
    domain, closure and volume mesh are skipped when [domain] enabled = false).
    Raises cityseam.config.ConfigError listing every problem of the file.
    """
    from . import buildings, closure, domain, export, footprints, surface, volume_mesh

    cfg = cs_config.load(config_path)
    seed = cfg.to_dict()
    doc = doc or FreeCAD.ActiveDocument or FreeCAD.newDocument(cfg.name.replace("-", "_") or "CitySeam")
    site = make_site(doc, config_path=config_path, name="Site", seed=seed)
    site.Label = f"Site {cfg.name}"
    objs = {"site": site}
    fp = footprints.make_footprints(doc, site, seed=seed)
    objs["footprints"] = fp
    if "buildings" in stages:
        objs["buildings"] = buildings.make_buildings(doc, fp, seed=seed)
    use_domain = cfg["domain"]["enabled"]
    if "domain" in stages and use_domain and "buildings" in objs:
        objs["domain"] = domain.make_domain(doc, objs["buildings"], seed=seed)
    if "surface" in stages and "buildings" in objs:
        objs["surface"] = surface.make_surface(doc, objs["buildings"], objs.get("domain"), seed=seed)
    if "closure" in stages and "domain" in objs and "surface" in objs:
        objs["closure"] = closure.make_closure(doc, objs["surface"], objs["domain"])
    if "volume_mesh" in stages and "closure" in objs:
        objs["volume_mesh"] = volume_mesh.make_volume_mesh(doc, objs["closure"], seed=seed)
    if "export" in stages:
        last = objs.get("volume_mesh") or objs.get("surface") or objs.get("buildings") or fp
        objs["export"] = export.make_export(doc, last, seed=seed)
    return objs


def document_from_run(doc, config_path: str, run_result, outdir: str):
    """Stage objects for a finished ``pipeline.run`` (its results primed, so nothing runs twice).

    run_result: cityseam.pipeline.RunResult. The objects get every property from the config
    (with [output] dir = ``outdir``), their caches the run's results; recompute only applies them.
    """
    from . import base as _base

    s = run_result.site
    stages = ["footprints", "buildings"]
    if s.spec is not None:
        stages.append("domain")
    if s.surface is not None:
        stages.append("surface")
    if s.closed is not None:
        stages.append("closure")
    if s.vmesh is not None:
        stages.append("volume_mesh")
    objs = load_site(doc, config_path, stages=tuple(stages))
    objs["site"].OutputDir = outdir
    rep = run_result.report
    results = {
        "footprints": s.footprints,
        "buildings": {"fset": s.footprints, "buildings": s.buildings, "report": rep.get("buildings", {})},
        "domain": s.spec,
        "surface": {"ground": s.ground, "surface": s.surface, "report": rep.get("surface", {}), "spec": s.spec},
        "closure": s.closed,
        "volume_mesh": s.vmesh,
    }
    for noun, obj in objs.items():
        if noun in results:
            obj.Proxy._cache = (_base.signature(obj), results[noun])
    return objs
