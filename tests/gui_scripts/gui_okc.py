"""Run inside the FreeCAD GUI (under Xvfb) by tests/test_workbench_gui.py.

Activates the workbench, runs its commands on the OKC sample through the worker, opens and
accepts a task panel, saves screenshots, and writes what it found to $CITYSEAM_GUI_RESULT (JSON).
Environment: CITYSEAM_GUI_OUT (screenshot folder), CITYSEAM_CONFIG (the OKC config),
CITYSEAM_GUI_STAGES ("buildings", "surface": up to the closed domain, or "all": Run all).
"""
import json
import os
import sys
import time
import traceback

import FreeCAD
import FreeCADGui

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from guikit import pump, zoom_to  # noqa: E402

OUT = os.environ["CITYSEAM_GUI_OUT"]
RESULT = os.environ["CITYSEAM_GUI_RESULT"]
CONFIG = os.environ["CITYSEAM_CONFIG"]
STAGES = os.environ.get("CITYSEAM_GUI_STAGES", "buildings")
result = {"ok": False, "steps": [], "screenshots": [], "errors": []}


def wait_for(runner, timeout=600.0):
    """Keep the GUI alive until the worker has finished; record how responsive it stayed
    (max_gap_s: the longest time the event loop was blocked)."""
    from PySide import QtGui
    t0 = time.monotonic()
    gaps = []
    last = time.monotonic()
    while runner.outcome is None and time.monotonic() - t0 < timeout:
        QtGui.QApplication.processEvents()
        now = time.monotonic()
        gaps.append(now - last)
        last = now
        time.sleep(0.02)
    pump(0.5)
    return {"seconds": round(time.monotonic() - t0, 2), "max_gap_s": round(max(gaps or [0.0]), 3)}


def shot_view(name):
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.SendMsgToActiveView("ViewFit")
    FreeCADGui.activeDocument().activeView().viewIsometric()
    FreeCADGui.SendMsgToActiveView("ViewFit")
    pump(0.3)
    path = os.path.join(OUT, name)
    FreeCADGui.ActiveDocument.ActiveView.saveImage(path, 1280, 900, "White")
    result["screenshots"].append(path)


def shot_window(name, fit=True):
    """The main window as the X server shows it (QWidget.grab misses the OpenGL 3D view)."""
    from PySide import QtGui
    from PySide import QtCore
    FreeCADGui.Selection.clearSelection()
    mw = FreeCADGui.getMainWindow()
    mw.move(0, 0)
    result["window_geometry"] = [mw.x(), mw.y(), mw.width(), mw.height()]
    dock = mw.findChild(QtGui.QDockWidget, "Combo View")
    if dock is not None and hasattr(mw, "resizeDocks"):
        mw.resizeDocks([dock], [440], QtCore.Qt.Horizontal)
    if fit:
        FreeCADGui.SendMsgToActiveView("ViewFit")
    pump(0.5)
    path = os.path.join(OUT, name)
    screen = QtGui.QApplication.primaryScreen() if hasattr(QtGui.QApplication, "primaryScreen") else None
    pix = screen.grabWindow(mw.winId()) if screen is not None else mw.grab()
    if pix.isNull():
        pix = mw.grab()
    if pix.width() != mw.width():  # device pixels (FreeCAD may scale by a few %) -> window pixels
        pix = pix.scaled(mw.width(), mw.height(), QtCore.Qt.KeepAspectRatio, QtCore.Qt.SmoothTransformation)
    pix.save(path)
    result["screenshots"].append(path)


def icon_sheet(name):
    """All command icons rendered by Qt on one strip (to look at them)."""
    from PySide import QtCore, QtGui
    import freecad_workbench
    from freecad_workbench import commands
    names = ["CitySeam"] + commands.TOOLBAR
    img = QtGui.QImage(72 * len(names), 72, QtGui.QImage.Format_ARGB32)
    img.fill(QtGui.QColor("white"))
    p = QtGui.QPainter(img)
    for i, n in enumerate(names):
        QtGui.QIcon(freecad_workbench.icon(n)).paint(p, QtCore.QRect(72 * i + 4, 4, 64, 64))
    p.end()
    path = os.path.join(OUT, name)
    img.save(path)
    result["screenshots"].append(path)


try:
    from PySide import QtGui
    mw = FreeCADGui.getMainWindow()
    mw.showNormal()
    mw.setGeometry(0, 0, 1280, 900)
    result["window"] = [mw.width(), mw.height(), mw.minimumSizeHint().width()]
    FreeCADGui.activateWorkbench("CitySeamWorkbench")
    pump(0.5)
    result["workbench"] = FreeCADGui.activeWorkbench().name()
    from freecad_workbench import commands
    result["commands"] = [c for c in commands.TOOLBAR if c in FreeCADGui.listCommands()]
    icon_sheet("icons.png")

    # New site from config: the command's own function (the file dialog is the only part skipped)
    FreeCAD.newDocument("okc")
    panel = commands.new_site_from_config(CONFIG)
    result["steps"].append(["new site", wait_for(panel.runner)])
    result["new_site_log"] = panel.runner.history
    doc = FreeCAD.ActiveDocument
    b = commands.find("buildings")
    fp = commands.find("footprints")
    result["footprints"] = {"input": fp.Input, "used": fp.Used, "rejected": fp.Rejected, "status": fp.Status}
    result["buildings"] = {"count": b.Count, "volume": b.Volume, "solids": len(b.Shape.Solids),
                           "shape_volume_m3": b.Shape.Volume / 1e9, "zmax_mm": b.Shape.BoundBox.ZMax,
                           "valid": b.Shape.isValid(), "status": b.Status}
    fp.ViewObject.Visibility = False
    shot_view("buildings.png")

    # open the Buildings task panel (as a double click does), change the engine, accept
    FreeCADGui.Selection.clearSelection()
    FreeCADGui.Selection.addSelection(b)
    FreeCADGui.runCommand("CitySeam_Buildings")
    pump(0.5)
    dlg = FreeCADGui.Control.activeDialog()
    result["buildings_panel_open"] = bool(dlg)
    shot_window("buildings_taskpanel.png")
    FreeCADGui.Control.closeDialog()
    pump(0.2)

    # the footprints panel: in-place validation of a bad value, then a good one, then OK
    from freecad_workbench.taskpanels.footprints import TaskPanel as FootprintsPanel
    fpanel = FootprintsPanel(fp)
    FreeCADGui.Control.showDialog(fpanel)
    pump(0.3)
    fpanel.settings.fields[("footprints", "height_scale")].editor.setText("-2")
    problems = fpanel.settings.validate()
    result["validation_bad"] = problems
    result["validation_label"] = fpanel.settings.fields[("footprints", "height_scale")].message.text()
    shot_window("footprints_validation.png")
    fpanel.settings.fields[("footprints", "height_scale")].editor.setText("1")
    result["validation_good"] = fpanel.settings.validate()
    fpanel.settings.fields[("footprints", "floor_height")].editor.setText("3.5")
    fpanel.accept()
    result["steps"].append(["footprints panel accept", wait_for(fpanel.runner)])
    result["accept_log"] = fpanel.runner.history
    result["floor_height_after"] = fp.FloorHeight
    result["panel_closed"] = not bool(FreeCADGui.Control.activeDialog())

    # a library error: one clear message, the reports behind "Show Details..."
    fpanel = FootprintsPanel(fp)
    FreeCADGui.Control.showDialog(fpanel)
    pump(0.3)
    fpanel.settings.fields[("footprints", "height_field")].editor.setEditText("NO_SUCH_FIELD")
    fpanel.accept()
    result["steps"].append(["failing run", wait_for(fpanel.runner)])
    boxes = [w for w in QtGui.QApplication.topLevelWidgets() if isinstance(w, QtGui.QMessageBox) and w.isVisible()]
    result["error_box"] = [boxes[0].text(), boxes[0].detailedText()[:2000]] if boxes else None
    if boxes:
        shot_window("error_message.png", fit=False)
        boxes[0].close()
    result["error_panel_still_open"] = bool(FreeCADGui.Control.activeDialog())
    report_view = mw.findChild(QtGui.QDockWidget, "Report view")
    if report_view is not None:
        report_view.hide()  # it opened with the error; the later pictures need the room
    fpanel.settings.fields[("footprints", "height_field")].editor.setEditText("AVGHT_M")
    fpanel.accept()
    result["steps"].append(["fixed run", wait_for(fpanel.runner)])
    result["fixed_status"] = [fp.Status, b.Status]

    # Cancel: rerun the buildings in the worker and cancel at once; the document stays as it was
    volume_before = b.Shape.Volume
    panel = commands.run_in_worker(b, "CitySeam: cancel test", force=True)
    pump(0.05)
    panel.runner.cancel()
    result["steps"].append(["cancelled run", wait_for(panel.runner)])
    result["cancel_outcome"] = panel.runner.outcome
    result["cancel_log"] = panel.runner.history
    result["cancel_volume_kept"] = abs(b.Shape.Volume - volume_before) < 1e-6 * volume_before
    FreeCADGui.Control.closeDialog()
    pump(0.2)

    # what the user clicked was echoed to the Python console as replayable commands (doCommand)
    console = [w for w in mw.findChildren(QtGui.QPlainTextEdit) if w.objectName() == "Python console"]
    text = console[0].toPlainText() if console else ""
    result["console_has_factory_calls"] = "cs_site.load_site(" in text and ".FloorHeight = 3.5" in text

    # the preference page: load, change, save, read back
    from freecad_workbench import preferences
    page = preferences.PreferencePage()
    page.loadSettings()
    page.widgets["NetgenThreads"].setValue(3)
    page.saveSettings()
    result["pref_threads"] = preferences.get("NetgenThreads")
    page.form.resize(460, 330)
    page.form.show()
    pump(0.3)
    page.form.grab().save(os.path.join(OUT, "preferences.png"))
    result["screenshots"].append(os.path.join(OUT, "preferences.png"))
    page.form.close()

    # the quality report, one click away
    from freecad_workbench import report_dialog
    dlg = report_dialog.show(commands.find("buildings"))
    dlg.findChild(QtGui.QTabWidget).setCurrentIndex(0)
    pump(0.5)
    result["report_tabs"] = dlg.findChild(QtGui.QTabWidget).count()
    pix = QtGui.QApplication.primaryScreen().grabWindow(dlg.winId())
    pix.save(os.path.join(OUT, "quality_report.png"))
    result["screenshots"].append(os.path.join(OUT, "quality_report.png"))
    dlg.close()

    if STAGES in ("surface", "all"):
        site = commands.find("site")
        FreeCADGui.doCommand(f"App.ActiveDocument.getObject({site.Name!r}).OutputDir = "
                             f"{os.path.join(OUT, 'case')!r}")
        if STAGES == "surface":
            # CFD domain (domain + surface + closed domain), run in the worker; no volume mesh
            FreeCADGui.runCommand("CitySeam_Domain")
            pump(0.3)
            FreeCADGui.Control.closeDialog()
            panel = commands.run_in_worker(commands.find("closure"), "CitySeam: closed domain")
        else:
            panel = commands.run_all()
        result["steps"].append(["run " + STAGES, wait_for(panel.runner, 2400)])
        result["run_log"] = panel.runner.history
        for noun in ("domain", "surface", "closure", "volume_mesh", "export"):
            o = commands.find(noun)
            result[noun] = {"status": o.Status if o else None}
        closure = commands.find("closure")
        if closure is not None and closure.Status == "ok":
            result["closure"]["watertight"] = closure.Watertight
            for o in doc.Objects:
                o.ViewObject.Visibility = o.Name == commands.find("surface").Name
            shot_view("surface.png")
            bb, sb = commands.find("buildings").Shape.BoundBox, commands.find("surface").Mesh.BoundBox
            zoom_to(bb.XMin, bb.YMin, sb.ZMin, bb.XMax, bb.YMax, sb.ZMin + bb.ZMax, margin=0)
            FreeCADGui.ActiveDocument.ActiveView.saveImage(os.path.join(OUT, "surface_closeup.png"), 1280, 900, "White")
            result["screenshots"].append(os.path.join(OUT, "surface_closeup.png"))
            shot_window("surface_window.png", fit=False)
            for o in doc.Objects:
                o.ViewObject.Visibility = o.Name == closure.Name
            closure.ViewObject.Transparency = 0
            shot_view("closed_domain.png")
            vm = commands.find("volume_mesh")
            if vm is not None and vm.Status == "ok":
                result["volume_mesh"]["tets"] = vm.Tetrahedra
                result["volume_mesh"]["type"] = vm.TypeId
                result["volume_mesh"]["colored"] = len(vm.FaceColors) == vm.Mesh.CountFacets > 0
                # CitySeam > Make FEM mesh (small mesh: no question asked)
                FreeCADGui.runCommand("CitySeam_MakeFemMesh")
                fems = [o for o in doc.Objects if o.TypeId == "Fem::FemMeshObject"]
                if fems:
                    fm = fems[0].FemMesh
                    result["volume_mesh"]["fem_tets"] = int(fm.VolumeCount)
                    result["volume_mesh"]["fem_groups"] = {
                        fm.getGroupName(g): len(fm.getGroupElements(g))
                        for g in fm.Groups if fm.getGroupElementType(g) == "Face"}
                    fems[0].ViewObject.Visibility = False
                    from PySide import QtCore, QtGui
                    result["volume_mesh"]["fem_state_of_source"] = list(vm.State)
                    for _ in range(10):
                        QtGui.QApplication.processEvents()
                    # where the model tree shows the Fem mesh: the label of its parent item
                    parents = []

                    def walk(item, parent_text):
                        if item.text(0) == fems[0].Label:
                            parents.append(parent_text)
                        for k in range(item.childCount()):
                            walk(item.child(k), item.text(0))

                    for tree in FreeCADGui.getMainWindow().findChildren(QtGui.QTreeWidget):
                        for k in range(tree.topLevelItemCount()):
                            walk(tree.topLevelItem(k), None)
                    result["volume_mesh"]["vp_children"] = [o.Name for o in vm.ViewObject.claimChildren()]
                    result["volume_mesh"]["fem_tree_parents"] = parents
                result["volume_mesh"]["patches"] = dict(zip(vm.PatchNames, vm.PatchCounts))
                for o in doc.Objects:
                    o.ViewObject.Visibility = o.Name == vm.Name
                shot_view("volume_mesh.png")
                shot_window("volume_mesh_window.png")
        ex = commands.find("export")
        if ex is not None:
            result["export"]["outputs"] = list(ex.Outputs)
    doc.saveAs(os.path.join(OUT, "gui_site.FCStd"))
    result["ok"] = True
except Exception:
    result["errors"].append(traceback.format_exc())
finally:
    with open(RESULT, "w") as fh:
        json.dump(result, fh, indent=1, default=str)
    os._exit(0)
