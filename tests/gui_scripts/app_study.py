"""Run under freecadcmd by tests/test_workbench_app.py: a wind Study at App level on a clip of OKC.

Makes the site's stage objects from $CITYSEAM_CONFIG (a config with [study] and a round domain),
adds a Study of the Export, recomputes (the cases are written), solves it headless
(freecad_workbench.objects.study.solve: cityseam.study.solve, then the comfort maps), reads the
comfort map back from the object, switches the map, saves, reopens and shows the solution again.
Writes what it measured to $CITYSEAM_APP_RESULT (JSON).
Environment: CITYSEAM_CONFIG, CITYSEAM_APP_OUT (a scratch folder), CITYSEAM_APP_RESULT.
"""
import json
import os
import traceback

import FreeCAD

CONFIG = os.environ["CITYSEAM_CONFIG"]
OUT = os.environ["CITYSEAM_APP_OUT"]
RESULT = os.environ["CITYSEAM_APP_RESULT"]
res = {"ok": False, "errors": []}


def map_facts(obj):
    m = obj.Mesh
    bb = m.BoundBox
    return {"facets": int(m.CountFacets), "cells": int(obj.MapCells), "colors": len(obj.FaceColors),
            "distinct_colors": sorted({tuple(round(c, 3) for c in col[:3]) for col in obj.FaceColors}),
            "bbox_m": [bb.XMin / 1000, bb.YMin / 1000, bb.ZMin / 1000, bb.XMax / 1000, bb.YMax / 1000, bb.ZMax / 1000],
            "legend": list(obj.Legend), "map": obj.Map, "maps": list(obj.getEnumerationsOfProperty("Map"))}


try:
    from cityseam import config as cs_config
    from freecad_workbench.objects import site as cs_site
    from freecad_workbench.objects import study as cs_study

    doc = FreeCAD.newDocument("study")
    objs = cs_site.load_site(doc, CONFIG)
    objs["site"].OutputDir = os.path.join(OUT, "run")
    seed = cs_config.load(CONFIG).to_dict()
    st = cs_study.make_study(doc, objs["export"], seed=seed)
    res["properties"] = {p: st.getTypeIdOfProperty(p) for p in st.PropertiesList}
    res["tooltips"] = {p: st.getDocumentationOfProperty(p) for p in ("Directions", "Sectors", "Height",
                                                                     "Resolution", "Climate", "Jobs")}
    res["values"] = {"Directions": list(st.Directions), "Sectors": st.Sectors, "Height": st.Height,
                     "Resolution": st.Resolution, "Climate": st.Climate, "Jobs": st.Jobs,
                     "Processors": objs["export"].Processors}
    res["site_members"] = [o.Name for o in cs_site.base.site_members(objs["site"])]
    doc.recompute()
    res["status"] = {o.Label: o.Status for o in doc.Objects if hasattr(o, "Status")}
    res["cases"] = list(st.Cases)
    res["study_dir"] = st.StudyDir
    res["allruns"] = [os.path.exists(os.path.join(st.StudyDir, c, "Allrun")) for c in st.Cases]
    res["map_before_solve"] = map_facts(st)
    progress = []
    cs_study.solve(st, progress=lambda m, f: progress.append((m, f)))
    res["progress"] = progress
    res["solve_status"] = st.SolveStatus
    res["case_summary"] = list(st.CaseSummary)
    res["comfort"] = map_facts(st)
    # the terrain under the map: the overlay floats [study] height above it
    surf = objs["surface"].Mesh.BoundBox
    res["terrain_z_m"] = [surf.ZMin / 1000, surf.ZMax / 1000]
    bb = objs["buildings"].Shape.BoundBox
    res["buildings_bbox_m"] = [bb.XMin / 1000, bb.YMin / 1000, bb.XMax / 1000, bb.YMax / 1000]
    ratio = [m for m in res["comfort"]["maps"] if m.startswith("speed ratio")][0]
    st.Map = ratio  # another map: the same cells, coloured by |U| / u_ref
    res["ratio"] = map_facts(st)
    st.Map = cs_study.COMFORT_MAP
    path = os.path.join(OUT, "study.FCStd")
    doc.saveAs(path)
    FreeCAD.closeDocument(doc.Name)
    doc = FreeCAD.openDocument(path)
    st = [o for o in doc.Objects if getattr(getattr(o, "Proxy", None), "NOUN", "") == "study"][0]
    res["reopened"] = {"directions": list(st.Directions), "facets": int(st.Mesh.CountFacets),
                       "colors": len(st.FaceColors), "map": st.Map}
    cs_study.load_solution(st)
    res["reloaded"] = map_facts(st)
    res["ok"] = True
except Exception:
    res["errors"].append(traceback.format_exc())
finally:
    with open(RESULT, "w") as fh:
        json.dump(res, fh, indent=1, default=str)
    from freecad_workbench import exit_headless
    exit_headless(0 if res["ok"] else 1)
