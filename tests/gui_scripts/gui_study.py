"""Run inside the FreeCAD GUI (under Xvfb) by tests/test_workbench_gui.py: a wind study as a user runs it.

New site from $CITYSEAM_CONFIG (a config with [study] and a round domain) and Run all, then
CitySeam_Study (the Study and its task panel), OK (the cases are written in the worker), Solve
(cityseam.study.solve and the comfort maps in the worker), screenshots of the site from above with
the comfort map shown and hidden (after a first Solve cancelled), and Validate on a coarse AIJ case A
(its scores and scatter plot in the result dialog).
Writes the result to $CITYSEAM_GUI_RESULT (JSON) and prints it as one line starting "CITYSEAM_RESULT ".
Environment: CITYSEAM_CONFIG, CITYSEAM_GUI_OUT (screenshots), CITYSEAM_GUI_RESULT,
CITYSEAM_VALIDATE_OUT (the validation folder; empty: Validate is skipped).
"""
import json
import os
import sys
import time
import traceback

import FreeCAD
import FreeCADGui

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from guikit import pump  # noqa: E402

CONFIG = os.environ["CITYSEAM_CONFIG"]
SHOTS = os.environ["CITYSEAM_GUI_OUT"]
RESULT = os.environ["CITYSEAM_GUI_RESULT"]
VALIDATE_OUT = os.environ.get("CITYSEAM_VALIDATE_OUT", "")
TIMEOUT = 600.0
result = {"ok": False, "errors": [], "screenshots": []}



def set_end_time(case_dirs, end, drop_results=False):
    """Set each case's controlDict endTime; drop_results: remove the time folders after 0 as well."""
    import re
    import shutil

    for case in case_dirs:
        cd = os.path.join(case, "system", "controlDict")
        with open(cd) as fh:
            text = fh.read()
        with open(cd, "w") as fh:
            fh.write(re.sub(r"(?m)^endTime(\s+)\S+;", lambda m: f"endTime{m.group(1)}{end};", text))
        if drop_results:
            for name in os.listdir(case):
                if name.replace(".", "", 1).isdigit() and float(name) > 0:
                    shutil.rmtree(os.path.join(case, name), ignore_errors=True)

def wait(predicate, timeout=TIMEOUT):
    from PySide import QtGui
    t0 = time.monotonic()
    while not predicate() and time.monotonic() - t0 < timeout:
        QtGui.QApplication.processEvents()
        time.sleep(0.02)
    pump(0.3)
    return round(time.monotonic() - t0, 2)


def top_view_shot(path, objs):
    doc = FreeCAD.ActiveDocument
    names = {o.Name for o in objs}
    for o in doc.Objects:
        if getattr(o, "ViewObject", None) is not None:
            o.ViewObject.Visibility = o.Name in names
    FreeCADGui.Selection.clearSelection()
    view = FreeCADGui.ActiveDocument.ActiveView
    view.viewTop()
    view.fitAll()
    pump(0.5)
    view.saveImage(path, 1000, 800, "White")
    result["screenshots"].append(path)


def shot_window(path):
    """The main window as the X server shows it (QWidget.grab misses the OpenGL 3D view)."""
    from PySide import QtCore, QtGui
    mw = FreeCADGui.getMainWindow()
    dock = mw.findChild(QtGui.QDockWidget, "Combo View")
    if dock is not None and hasattr(mw, "resizeDocks"):
        mw.resizeDocks([dock], [460], QtCore.Qt.Horizontal)
    pump(0.5)
    pix = QtGui.QApplication.primaryScreen().grabWindow(mw.winId())
    if pix.isNull():
        pix = mw.grab()
    pix.save(path)
    result["screenshots"].append(path)


try:
    from PySide import QtGui
    os.makedirs(SHOTS, exist_ok=True)
    mw = FreeCADGui.getMainWindow()
    mw.showNormal()
    mw.setGeometry(0, 0, 1280, 900)
    FreeCADGui.activateWorkbench("CitySeamWorkbench")
    pump(0.5)
    from freecad_workbench import commands
    from freecad_workbench.taskpanels import study as tp_study

    result["commands"] = [c for c in FreeCADGui.listCommands() if c.startswith("CitySeam_")]
    FreeCAD.newDocument("study")
    panel = commands.new_site_from_config(CONFIG)
    wait(lambda: panel.runner.outcome is not None)
    site = commands.find("site")
    FreeCADGui.doCommand(f"App.ActiveDocument.getObject({site.Name!r}).OutputDir = "
                         f"{os.path.join(os.path.dirname(RESULT), 'out')!r}")
    panel = commands.run_all()
    result["run_all_s"] = wait(lambda: panel.runner.outcome is not None)
    result["run_all"] = panel.runner.outcome

    # CitySeam_Study: the object (through doCommand) and its task panel with the legend
    FreeCADGui.runCommand("CitySeam_Study")
    pump(0.5)
    st = commands.find("study")
    result["study_made"] = st is not None
    legend = mw.findChild(QtGui.QGroupBox, "CitySeamStudyLegend")
    result["legend_before_solve"] = legend.findChildren(QtGui.QLabel)[0].text() if legend is not None else None
    shot_window(os.path.join(SHOTS, "study_panel.png"))
    FreeCADGui.Control.closeDialog()
    pump(0.3)
    panel = tp_study.TaskPanel(st)
    FreeCADGui.Control.showDialog(panel)
    pump(0.3)
    f = panel.settings.fields[("study", "directions")]
    result["directions_text"] = f.editor.text()
    result["directions_value"] = f.value()
    f.editor.setText("0 , 180, x")
    result["directions_bad"] = panel.settings.validate()
    f.editor.setText("0, 180")
    result["directions_good"] = panel.settings.validate()
    panel.accept()  # writes the cases in the worker
    result["study_s"] = wait(lambda: panel.runner.outcome is not None)
    result["study_status"] = st.Status
    result["cases"] = list(st.Cases)

    # a first Solve, cancelled while the solvers run: the study stays unsolved. Its cases get a far end
    # time first, so that the Cancel always lands while they run, however fast the machine is
    cells = st.MapCells
    study_dir = os.path.join(os.path.dirname(st.StudyDir), "study")
    case_dirs = [os.path.join(study_dir, c) for c in st.Cases]
    set_end_time(case_dirs, 100000)
    sp2 = tp_study.solve_in_worker(st)
    wait(lambda: sp2.runner.running and any("iteration" in h for h in sp2.runner.history), 120)
    sp2.reject()  # the panel's Cancel while running
    result["cancel_s"] = wait(lambda: sp2.outcome is not None, 120)
    result["cancel_outcome"] = sp2.outcome
    result["cancel_log"] = list(sp2.runner.history)[-5:]
    with open(os.path.join(os.path.dirname(st.StudyDir), "study", "report.json")) as fh:
        result["cancel_report_status"] = json.load(fh)["status"]
    result["cancel_kept"] = st.MapCells == cells == 0 and st.SolveStatus == ""
    FreeCADGui.Control.closeDialog()
    pump(0.3)
    set_end_time(case_dirs, 10, drop_results=True)

    # Solve: the cases in the worker, then the comfort maps, then the map over the site
    sp = tp_study.solve_in_worker(st)
    result["solve_s"] = wait(lambda: sp.outcome is not None)
    result["solve_outcome"] = sp.outcome
    result["solve_log"] = list(sp.runner.history)[-20:]
    result["solve_status"] = st.SolveStatus
    result["map_cells"] = st.MapCells
    result["map_facets"] = int(st.Mesh.CountFacets)
    result["legend"] = list(st.Legend)
    result["colors_in_map"] = sorted({"#" + "".join(f"{round(255 * v):02x}" for v in c[:3]) for c in st.FaceColors})
    result["legend_swatches"] = len(sp.legend.findChildren(QtGui.QLabel, "CitySeamLegendSwatch"))
    surf = commands.find("surface")
    shot_window(os.path.join(SHOTS, "study_solved_window.png"))
    top_view_shot(os.path.join(SHOTS, "study_map_on.png"), [surf, st])
    top_view_shot(os.path.join(SHOTS, "study_map_off.png"), [surf])
    st.ViewObject.Visibility = True
    FreeCADGui.Control.closeDialog()
    pump(0.3)

    if VALIDATE_OUT:
        from freecad_workbench.taskpanels import validate as tp_validate
        FreeCADGui.runCommand("CitySeam_Validate")
        pump(0.3)
        FreeCADGui.Control.closeDialog()
        vp = tp_validate.open_panel(VALIDATE_OUT)
        vp.cells.setValue(4)
        vp.iterations.setValue(10)
        result["validate_args"] = vp.arguments()
        vp.accept()
        result["validate_s"] = wait(lambda: vp.runner.outcome is not None)
        result["validate_outcome"] = vp.runner.outcome
        result["validate_log"] = list(vp.runner.history)[-8:]
        dlg = vp.dialog
        result["validate_dialog"] = dlg is not None and dlg.isVisible()
        if dlg is not None:
            result["validate_rows"] = [[dlg.table.item(i, j).text() for j in range(dlg.table.columnCount())]
                                       for i in range(dlg.table.rowCount())]
            result["validate_images"] = dlg.images
            label = dlg.findChild(QtGui.QLabel, "CitySeamScatter")
            result["validate_shown_pixmap"] = [label.pixmap().width(), label.pixmap().height()] \
                if label is not None and label.pixmap() is not None else None
            pump(0.5)
            path = os.path.join(SHOTS, "validate_dialog.png")
            dlg.grab().save(path)
            result["screenshots"].append(path)
            dlg.close()
    result["ok"] = bool(result["run_all"] and result["solve_outcome"] and result["map_cells"] > 0)
except Exception:
    result["errors"].append(traceback.format_exc())
finally:
    try:
        with open(RESULT, "w") as fh:
            json.dump(result, fh, indent=1, default=str)
    finally:
        summary = {k: result.get(k) for k in ("ok", "map_cells", "solve_outcome", "errors")}
        os.write(1, ("CITYSEAM_RESULT " + json.dumps(summary, default=str) + "\n").encode())
        os._exit(0 if result["ok"] else 1)
