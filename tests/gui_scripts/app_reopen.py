"""Run under freecadcmd: open $CITYSEAM_DOCUMENT, recompute everything, report the objects (JSON)."""
import json
import os
import traceback

import FreeCAD

res = {"ok": False, "objects": {}, "errors": []}
try:
    doc = FreeCAD.openDocument(os.environ["CITYSEAM_DOCUMENT"])
    for o in doc.Objects:
        if getattr(getattr(o, "Proxy", None), "NOUN", None) in ("footprints", "buildings"):
            o.touch()
    doc.recompute()
    for o in doc.Objects:
        noun = getattr(getattr(o, "Proxy", None), "NOUN", None)
        if noun is None:
            continue
        d = {"status": o.Status}
        if noun == "buildings":
            d.update(volume=float(sum(s.Volume for s in o.Shape.Solids)) / 1e9, valid=bool(o.Shape.isValid()))
        res["objects"][noun] = d
    res["ok"] = True
except Exception:
    res["errors"].append(traceback.format_exc())
finally:
    with open(os.environ["CITYSEAM_APP_RESULT"], "w") as fh:
        json.dump(res, fh, indent=1)
    os._exit(0)
