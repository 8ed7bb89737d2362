"""Export: write the site's results in the configured formats (pipeline.stage_export).

Owns the [case] settings (OpenFOAM case); the formats are [output] formats (site) and
[mesh] formats (volume mesh). Writes into the site's OutputDir (atomically, by the library).
"""
import os

from . import base

NOUN_ORDER = ("footprints", "buildings", "domain", "surface", "volume_mesh")  # what the writers use


class ExportProxy(base.StageProxy):
    Type = "CitySeam::Export"
    NOUN = "export"
    SECTIONS = ("case",)
    READS = None
    LINKS = (("Source", "the last stage to export (volume mesh, surface or buildings); "
              "everything upstream of it is exported too", True),)
    OUTPUTS = (("App::PropertyStringList", "Outputs", "files and folders written by the last export"),
               ("App::PropertyPath", "WrittenTo", "the output folder of the last export"))

    def step_inputs(self, obj):
        found = {o.Proxy.NOUN: o for o in base.chain(obj.Source)} if obj.Source else {}
        return [found.get(n) for n in NOUN_ORDER]

    def compute(self, cfg, tol, inputs, progress, cancel):
        r = dict(zip(NOUN_ORDER, inputs))
        site = site_from_results(cfg, tol, r)
        outdir = cfg["output"]["dir"]
        os.makedirs(outdir, exist_ok=True)
        progress(f"writing to {outdir}", 0.05)
        paths = export_site(cfg, site, outdir, r, progress)
        return {"outdir": outdir, "outputs": [str(p) for p in paths]}

    def apply(self, obj, result):
        obj.Outputs = result["outputs"]
        obj.WrittenTo = result["outdir"]
        base.set_report(obj, result)


def make_export(doc, source, seed=None, name: str = "Export"):
    """An Export of ``source`` and everything upstream of it."""
    obj = doc.addObject("App::FeaturePython", name)
    ExportProxy(obj, seed)
    obj.Source = source
    base.add_to_site(obj, base.find_site(source))
    base.attach_view_provider(obj, "export")
    return obj


def site_from_results(cfg, tol, r: dict):
    """A cityseam.pipeline.Site from the stage objects' results ({noun: result})."""
    from cityseam import pipeline

    site = pipeline.Site(cfg=cfg, tol=tol)
    if r.get("buildings") is not None:
        site.footprints = r["buildings"]["fset"]
        site.buildings = r["buildings"]["buildings"]
    elif r.get("footprints") is not None:
        site.footprints = r["footprints"]
    site.spec = r.get("domain")
    if r.get("surface") is not None:
        site.ground = r["surface"]["ground"]
        site.surface = r["surface"]["surface"]
    site.closed = r.get("closure")
    site.vmesh = r.get("volume_mesh")
    return site


def export_site(cfg, site, outdir: str, r: dict, progress) -> list:
    """The export stage (pipeline.stage_export, the same writer as `cityseam run`) and report.json."""
    from cityseam import pipeline
    from cityseam.core.report import Report

    report = Report(cfg.source, cfg.to_dict())
    paths = pipeline.stage_export(cfg, site, outdir, report, ("footprints",))
    # the stage reports, in the order `cityseam run` writes them
    if r.get("buildings") is not None:
        report.section("buildings", r["buildings"]["report"] or {})
    if r.get("surface") is not None:
        report.section("surface", r["surface"]["report"] or {})
    paths += pipeline.stage_export(cfg, site, outdir, report, ("buildings", "surface", "mesh"), progress)
    report.add_outputs(paths)
    report.finish("ok")
    paths.append(report.write(os.path.join(outdir, "report.json")))
    return paths
