"""The README's screenshot of the comfort map over Oklahoma City (run by hand under Xvfb, not a test).

Shows a study solved by the command line (`cityseam run CONFIG`, `cityseam solve DIR`) in the GUI:
the site's surface from CONFIG, a Study whose StudyDir is DIR/study (not recomputed: that would
rewrite the cases), its comfort map and the Study panel with the legend.
Environment: CITYSEAM_CONFIG, CITYSEAM_STUDY_DIR (DIR/study), CITYSEAM_GUI_SHOT (the PNG to write).

    QTWEBENGINE_CHROMIUM_FLAGS=--no-sandbox xvfb-run -a -s "-screen 0 1280x900x24 -dpi 96" \\
        freecad tests/gui_scripts/gui_study_docs.py
"""
import os
import sys
import traceback

import FreeCAD
import FreeCADGui

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from guikit import pump  # noqa: E402

code = 1
try:
    from PySide import QtCore, QtGui
    mw = FreeCADGui.getMainWindow()
    mw.showNormal()
    mw.setGeometry(0, 0, 1280, 900)
    FreeCADGui.activateWorkbench("CitySeamWorkbench")
    from freecad_workbench.objects import site as cs_site
    from freecad_workbench.objects import study as cs_study

    doc = FreeCAD.newDocument("okc")
    from cityseam import config as cs_config
    objs = cs_site.load_site(doc, os.environ["CITYSEAM_CONFIG"],
                             stages=("footprints", "buildings", "surface", "export"))
    objs["surface"].recompute()
    st = cs_study.make_study(doc, objs["export"], seed=cs_config.load(os.environ["CITYSEAM_CONFIG"]).to_dict())
    st.StudyDir = os.environ["CITYSEAM_STUDY_DIR"]
    cs_study.load_solution(st)
    for o in doc.Objects:
        if getattr(o, "ViewObject", None) is not None:
            o.ViewObject.Visibility = o.Name in (objs["surface"].Name, st.Name)
    FreeCADGui.ActiveDocument.setEdit(st.Name)
    dock = mw.findChild(QtGui.QDockWidget, "Combo View")
    if dock is not None and hasattr(mw, "resizeDocks"):
        mw.resizeDocks([dock], [470], QtCore.Qt.Horizontal)
    view = FreeCADGui.ActiveDocument.ActiveView
    view.viewIsometric()
    view.fitAll()
    pump(1.0)
    bb = st.Mesh.BoundBox
    from guikit import zoom_to
    zoom_to(bb.XMin, bb.YMin, bb.ZMin, bb.XMax, bb.YMax, bb.ZMax + 150000, margin=10)
    pump(1.0)
    pix = QtGui.QApplication.primaryScreen().grabWindow(mw.winId())
    pix.save(os.environ["CITYSEAM_GUI_SHOT"])
    code = 0
except Exception:
    os.write(2, traceback.format_exc().encode())
finally:
    os._exit(code)
