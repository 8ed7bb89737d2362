"""Export: write the site's results in the configured formats (pipeline.stage_export).

Owns the [case] settings (OpenFOAM case); the formats are [output] formats (site) and
[mesh] formats (volume mesh). Writes into the site's OutputDir (atomically, by the library).
"""
import os

from . import base

NOUN_ORDER = ("footprints", "buildings", "domain", "surface", "closure", "volume_mesh")


class ExportProxy(base.StageProxy):
    Type = "CitySeam::Export"
    NOUN = "export"
    SECTIONS = ("case",)
    LINKS = (("Source", "the last stage to export (volume mesh, surface or buildings); "
              "everything upstream of it is exported too", True),)
    OUTPUTS = (("App::PropertyStringList", "Outputs", "files and folders written by the last export"),
               ("App::PropertyPath", "WrittenTo", "the output folder of the last export"))

    def step_inputs(self, obj):
        found = {o.Proxy.NOUN: o.Proxy for o in base.chain(obj.Source)} if obj.Source else {}
        return [found.get(n) for n in NOUN_ORDER]

    def compute(self, cfg, tol, inputs, progress, cancel):
        from cityseam import pipeline

        r = dict(zip(NOUN_ORDER, inputs))
        site = pipeline.Site(cfg=cfg, tol=tol)
        if r["buildings"] is not None:
            site.footprints = r["buildings"]["fset"]
            site.buildings = r["buildings"]["buildings"]
        elif r["footprints"] is not None:
            site.footprints = r["footprints"]
        site.spec = r["domain"]
        if r["surface"] is not None:
            site.ground = r["surface"]["ground"]
            site.surface = r["surface"]["surface"]
        site.closed = r["closure"]
        site.vmesh = r["volume_mesh"]
        outdir = cfg["output"]["dir"]
        os.makedirs(outdir, exist_ok=True)
        progress(f"writing to {outdir}", 0.1)
        if hasattr(pipeline, "stage_export"):
            paths = pipeline.stage_export(cfg, site, outdir)
        else:
            paths = pipeline.stage_export_buildings(cfg, site, outdir)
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
