"""Run under freecadcmd by tests/test_workbench_app.py: the CitySeam objects at App level on OKC.

Creates the stage objects from samples/okc/okc.toml, recomputes, changes a property, saves,
closes, reopens and recomputes again; writes what it measured to $CITYSEAM_APP_RESULT (JSON).
Environment: CITYSEAM_CONFIG, CITYSEAM_APP_OUT (a scratch folder), CITYSEAM_APP_STAGES
(comma-separated later stages for the second document, e.g. "domain,surface,closure"; empty: none).
"""
import json
import os
import traceback

import FreeCAD

CONFIG = os.environ["CITYSEAM_CONFIG"]
OUT = os.environ["CITYSEAM_APP_OUT"]
RESULT = os.environ["CITYSEAM_APP_RESULT"]
STAGES = tuple(s for s in os.environ.get("CITYSEAM_APP_STAGES", "").split(",") if s)
res = {"ok": False, "errors": []}


MM3_PER_M3 = 1e9  # the shapes are in FreeCAD's millimetres


def solids_facts(shape):
    solids = shape.Solids
    return {"solids": len(solids), "valid": bool(shape.isValid()) and all(s.isValid() for s in solids),
            "closed": all(s.isClosed() for s in solids), "volume": float(sum(s.Volume for s in solids)) / MM3_PER_M3,
            "zmax_m": shape.BoundBox.ZMax / 1000.0}


def mesh_facts(obj):
    m = obj.Mesh
    return {"facets": int(m.CountFacets), "solid": bool(m.isSolid()), "status": obj.Status,
            "watertight": bool(obj.Watertight), "patches": dict(zip(obj.PatchNames, obj.PatchCounts)),
            "colors": len(obj.FaceColors)}


def snapshot(doc):
    out = {}
    for o in doc.Objects:
        proxy = getattr(o, "Proxy", None)
        noun = getattr(proxy, "NOUN", None)
        if noun is None:
            continue
        d = {"status": o.Status, "type": o.TypeId, "label": o.Label}
        if noun == "footprints":
            d.update(input=o.Input, used=o.Used, repaired=o.Repaired, rejected=o.Rejected,
                     faces=len(o.Shape.Faces), origin=list(o.Origin))
        elif noun == "buildings":
            d.update(solids_facts(o.Shape), count=o.Count, volume_prop=o.Volume, engine=o.Engine)
        elif noun == "domain":
            d.update(height=o.BuildingHeight, blockage=o.Blockage, area=o.Area,
                     shape_valid=bool(o.Shape.isValid()) if not o.Shape.isNull() else False)
        elif noun in ("surface", "closure"):
            d.update(mesh_facts(o))
        elif noun == "volume_mesh":
            d.update(nodes=o.Nodes, tets=o.Tetrahedra, data_tets=len(o.Proxy.restore(o).tets),
                     shown_faces=o.Mesh.CountFacets, patches=dict(zip(o.PatchNames, o.PatchCounts)))
        elif noun == "export":
            d.update(outputs=list(o.Outputs))
        out[noun] = d
    return out


try:
    from freecad_workbench.objects import site

    # A: footprints and buildings; a property change, save, reopen (an "older file"), recompute
    doc = FreeCAD.newDocument("okc_app")
    objs = site.load_site(doc, CONFIG, stages=("footprints", "buildings"))
    doc.recompute()
    res["first"] = snapshot(doc)
    fp = objs["footprints"]
    # the exact volume: the sum of the prisms (the OKC footprints are disjoint)
    from cityseam.core import geometry
    fset = fp.Proxy.result()
    res["prism_volume"] = float(sum(geometry.polygon_area(f.shell, f.holes) * (f.top - f.base)
                                    for f in fset.footprints))
    res["tooltips"] = {"HeightField": fp.getDocumentationOfProperty("HeightField"),
                       "Engine": objs["buildings"].getDocumentationOfProperty("Engine")}

    # change a property: every dependent recomputes (heights x 2 -> volumes x 2)
    fp.HeightScale = 2.0
    res["touched_after_change"] = sorted(o.Name for o in doc.Objects if "Touched" in o.State)
    doc.recompute()
    res["scaled"] = snapshot(doc)

    fp.removeProperty("GroundReference")  # as if the file was written before that key existed
    path = os.path.join(OUT, "okc_app.FCStd")
    doc.saveAs(path)
    FreeCAD.closeDocument(doc.Name)

    doc = FreeCAD.openDocument(path)
    res["reopened"] = snapshot(doc)
    fp = doc.getObject("Footprints")
    res["restored_property"] = "GroundReference" in fp.PropertiesList
    res["restored_ground_reference"] = getattr(fp, "GroundReference", None)
    res["cache_after_reopen"] = fp.Proxy.result() is not None
    fp.HeightScale = 1.0
    doc.recompute()
    res["after_reopen"] = snapshot(doc)
    FreeCAD.closeDocument(doc.Name)

    # B: the whole chain (domain, surface, closed domain[, volume mesh]); save, reopen, change the
    # wind direction and recompute (the upstream results are recomputed on demand)
    if STAGES:
        doc = FreeCAD.newDocument("okc_chain")
        objs = site.load_site(doc, CONFIG, stages=("footprints", "buildings") + STAGES)
        doc.recompute()
        res["chain_first"] = snapshot(doc)
        path = os.path.join(OUT, "okc_chain.FCStd")
        doc.saveAs(path)
        FreeCAD.closeDocument(doc.Name)
        doc = FreeCAD.openDocument(path)
        res["chain_reopened"] = snapshot(doc)
        dom = next(o for o in doc.Objects if getattr(getattr(o, "Proxy", None), "NOUN", "") == "domain")
        dom.WindFrom = 270.0
        doc.recompute()
        res["chain_wind270"] = snapshot(doc)
    res["ok"] = True
except Exception:
    res["errors"].append(traceback.format_exc())
finally:
    with open(RESULT, "w") as fh:
        json.dump(res, fh, indent=1, default=str)
    os._exit(0)
