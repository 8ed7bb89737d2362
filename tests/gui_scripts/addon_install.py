"""GUI under Xvfb, FreeCAD user folder = an Addon-Manager-style copy of the repository (a git
clone in Mod/CitySeam, no .venv): the workbench loads, activates, registers its commands and
tells the user which packages are missing and how to install them."""
import json
import os
import traceback

import FreeCAD
import FreeCADGui
from PySide import QtCore, QtGui

RESULT = os.environ["CITYSEAM_GUI_RESULT"]
result = {"ok": False, "errors": []}


def finish():
    try:
        result["workbenches"] = sorted(FreeCADGui.listWorkbenches())
        FreeCADGui.activateWorkbench("CitySeamWorkbench")
        for _ in range(20):
            QtGui.QApplication.processEvents()
        import freecad_workbench
        import cityseam
        result["workbench_file"] = os.path.realpath(freecad_workbench.__file__)
        result["library_file"] = os.path.realpath(cityseam.__file__)
        result["active"] = FreeCADGui.activeWorkbench().name()
        result["commands"] = sorted(c for c in FreeCADGui.listCommands() if c.startswith("CitySeam_"))
        boxes = [w for w in QtGui.QApplication.topLevelWidgets()
                 if w.objectName() == "CitySeamMissingPackages" and w.isVisible()]
        result["missing_box"] = boxes[0].text() if boxes else None
        from freecad_workbench import deps
        result["missing"] = deps.missing()
        result["ok"] = True
    except Exception:
        result["errors"].append(traceback.format_exc())
    finally:
        with open(RESULT, "w") as fh:
            json.dump(result, fh, indent=1)
        os._exit(0)


QtCore.QTimer.singleShot(1000, finish)
