"""freecadcmd in an Addon-Manager-style install after `make setup`: the library and workbench
objects load from the installed copy and build the OKC footprints and buildings."""
import json
import os
import traceback

import FreeCAD

res = {"ok": False, "errors": []}
try:
    import cityseam
    import freecad_workbench
    from freecad_workbench import deps
    from freecad_workbench.objects import site

    res["workbench_file"] = os.path.realpath(freecad_workbench.__file__)
    res["library_file"] = os.path.realpath(cityseam.__file__)
    res["missing"] = deps.missing()
    doc = FreeCAD.newDocument("addon")
    objs = site.load_site(doc, os.environ["CITYSEAM_CONFIG"], stages=("footprints", "buildings"))
    doc.recompute()
    b = objs["buildings"]
    res["status"] = b.Status
    res["solids"] = len(b.Shape.Solids)
    res["valid"] = bool(b.Shape.isValid())
    res["ok"] = True
except Exception:
    res["errors"].append(traceback.format_exc())
finally:
    with open(os.environ["CITYSEAM_APP_RESULT"], "w") as fh:
        json.dump(res, fh, indent=1)
    os._exit(0)
