"""Run inside the FreeCAD GUI (under Xvfb) by tests/test_workbench_gui_full.py.

The full Oklahoma City sample (samples/okc/okc.toml) from a new site to an OpenFOAM case with
"Run all", as a user would: activate the workbench, New site (its own function through the
factories / doCommand; only the file dialog is skipped), Run all in the worker, while a QTimer
ticks every 50 ms; the longest gap between two ticks is how long the GUI froze.
Writes the result to $CITYSEAM_GUI_RESULT (JSON) and prints it as one line starting "CITYSEAM_RESULT ".
Environment: CITYSEAM_CONFIG (default samples/okc/okc.toml), CITYSEAM_GUI_OUT (output folder of the
case), CITYSEAM_GUI_SHOTS (screenshot folder, default docs/screenshots).
"""
import functools
import json
import os
import sys
import time
import traceback

import FreeCAD
import FreeCADGui

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import guikit  # noqa: E402
from guikit import zoom_to  # noqa: E402

pump = functools.partial(guikit.pump, tick=0.01)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIG = os.environ.get("CITYSEAM_CONFIG", os.path.join(ROOT, "samples", "okc", "okc.toml"))
OUT = os.environ.get("CITYSEAM_GUI_OUT", os.path.join(ROOT, "tests", "output", "gui_okc_full"))
SHOTS = os.environ.get("CITYSEAM_GUI_SHOTS", os.path.join(ROOT, "docs", "screenshots"))
RESULT = os.environ.get("CITYSEAM_GUI_RESULT", os.path.join(OUT, "result.json"))
TIMEOUT = float(os.environ.get("CITYSEAM_GUI_TIMEOUT", "1800"))
PATCHES = ("terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top")
result = {"ok": False, "errors": [], "screenshots": []}


class Ticker:
    """A 50 ms QTimer; the longest time between two of its ticks is the longest GUI freeze."""

    def __init__(self):
        from PySide import QtCore
        self.last = None
        self.max_gap = 0.0
        self.ticks = 0
        self.timer = QtCore.QTimer()
        self.timer.setInterval(50)
        self.timer.timeout.connect(self.tick)

    def tick(self):
        now = time.monotonic()
        if self.last is not None:
            self.max_gap = max(self.max_gap, now - self.last)
        self.last = now
        self.ticks += 1

    def start(self):
        self.last = time.monotonic()
        self.timer.start()

    def stop(self):
        self.timer.stop()


def wait_for(runner, timeout):
    """Spin the Qt event loop until the worker is done; returns (seconds, longest tick gap in s)."""
    from PySide import QtGui
    ticker = Ticker()
    t0 = time.monotonic()
    ticker.start()
    while runner.outcome is None and time.monotonic() - t0 < timeout:
        QtGui.QApplication.processEvents()
        time.sleep(0.01)
    pump(0.5)
    ticker.stop()
    return {"seconds": round(time.monotonic() - t0, 2), "max_gap_s": round(ticker.max_gap, 3),
            "ticks": ticker.ticks, "outcome": runner.outcome}


def shot_view(path):
    FreeCADGui.Selection.clearSelection()
    view = FreeCADGui.ActiveDocument.ActiveView
    view.viewIsometric()
    FreeCADGui.SendMsgToActiveView("ViewFit")
    pump(0.5)
    view.saveImage(path, 1280, 900, "White")
    result["screenshots"].append(path)


def shot_window(path):
    """The main window as the X server shows it (QWidget.grab misses the OpenGL 3D view)."""
    from PySide import QtCore, QtGui
    mw = FreeCADGui.getMainWindow()
    mw.move(0, 0)
    dock = mw.findChild(QtGui.QDockWidget, "Combo View")
    if dock is not None and hasattr(mw, "resizeDocks"):
        mw.resizeDocks([dock], [440], QtCore.Qt.Horizontal)
    FreeCADGui.SendMsgToActiveView("ViewFit")
    pump(0.5)
    pix = QtGui.QApplication.primaryScreen().grabWindow(mw.winId())
    if pix.isNull():
        pix = mw.grab()
    if pix.width() != mw.width():
        pix = pix.scaled(mw.width(), mw.height(), QtCore.Qt.KeepAspectRatio, QtCore.Qt.SmoothTransformation)
    pix.save(path)
    result["screenshots"].append(path)


def boundary_patches(path):
    """Patch names of an OpenFOAM polyMesh/boundary file (the dictionary's keys)."""
    import re
    text = open(path).read()
    body = text[text.index("(", text.index("FoamFile")):] if "FoamFile" in text else text
    body = re.sub(r"/\*.*?\*/", "", re.sub(r"//[^\n]*", "", body), flags=re.S)
    return re.findall(r"^\s*([A-Za-z_][\w.:-]*)\s*\{", body, flags=re.M)


t_start = time.monotonic()
try:
    os.makedirs(OUT, exist_ok=True)
    os.makedirs(SHOTS, exist_ok=True)
    mw = FreeCADGui.getMainWindow()
    mw.showNormal()
    mw.setGeometry(0, 0, 1280, 900)
    FreeCADGui.activateWorkbench("CitySeamWorkbench")
    pump(0.5)
    result["workbench"] = FreeCADGui.activeWorkbench().name()
    from freecad_workbench import commands

    FreeCAD.newDocument("okc")
    panel = commands.new_site_from_config(CONFIG)  # CitySeam_NewSite without its file dialog
    if panel is None:
        raise RuntimeError(f"{CONFIG}: New site refused the config")
    result["new_site"] = wait_for(panel.runner, TIMEOUT)
    site = commands.find("site")
    FreeCADGui.doCommand(f"App.ActiveDocument.getObject({site.Name!r}).OutputDir = {OUT!r}")

    panel = commands.run_all()  # CitySeam_RunAll
    result["run_all"] = wait_for(panel.runner, TIMEOUT)
    result["run_log"] = list(panel.runner.history)[-40:]
    for noun in ("footprints", "buildings", "domain", "surface", "closure", "volume_mesh", "export"):
        o = commands.find(noun)
        result.setdefault("status", {})[noun] = o.Status if o is not None else None

    vm = commands.find("volume_mesh")
    vmesh = vm.Proxy.restore(vm)  # what a reopened document reads: the VolumeData .npz
    result["tets"] = int(len(vmesh.tets))
    result["tets_property"] = int(vm.Tetrahedra)
    result["mesh_type"] = vm.TypeId
    result["shown_faces"] = int(vm.Mesh.CountFacets)
    result["face_colors"] = len(vm.FaceColors)
    result["face_groups"] = dict(zip(vm.PatchNames, vm.PatchCounts))
    result["boundary_faces"] = int(len(vmesh.bfaces))
    boundary = os.path.join(OUT, "openfoam", "constant", "polyMesh", "boundary")
    result["boundary_file"] = boundary
    result["boundary_exists"] = os.path.isfile(boundary)
    result["patches"] = boundary_patches(boundary) if result["boundary_exists"] else []

    doc = FreeCAD.ActiveDocument
    for o in doc.Objects:
        if hasattr(o, "ViewObject") and o.ViewObject is not None:
            o.ViewObject.Visibility = o.Name == vm.Name
    # new volume meshes hide the domain's top (the view's HiddenPatches): the city shows inside
    result["hidden_patches"] = list(vm.ViewObject.HiddenPatches)
    shot_view(os.path.join(SHOTS, "okc_full_volume_mesh.png"))
    bb = commands.find("buildings").Shape.BoundBox
    zoom_to(bb.XMin, bb.YMin, bb.ZMin, bb.XMax, bb.YMax, bb.ZMax, margin=20)
    view = FreeCADGui.ActiveDocument.ActiveView
    view.saveImage(os.path.join(SHOTS, "okc_full_volume_mesh_city.png"), 1280, 900, "White")
    result["screenshots"].append(os.path.join(SHOTS, "okc_full_volume_mesh_city.png"))
    shot_window(os.path.join(SHOTS, "okc_full_window.png"))
    # every patch shown again: only the display changes, the object stays up to date
    t_show = time.monotonic()
    vm.ViewObject.HiddenPatches = []
    result["show_all_s"] = round(time.monotonic() - t_show, 2)
    result["shown_faces_all"] = int(vm.Mesh.CountFacets)
    result["face_colors_all"] = len(vm.FaceColors)
    result["state_after_show_all"] = list(vm.State)
    missing = [p for p in PATCHES if p not in result["patches"] or p not in result["face_groups"]]
    result["ok"] = (result["run_all"]["outcome"] is True and result["tets"] > 0
                    and result["boundary_exists"] and not missing)
    if missing:
        result["errors"].append(f"patches missing: {missing}")
except Exception:
    result["errors"].append(traceback.format_exc())
finally:
    result["wall_s"] = round(time.monotonic() - t_start, 1)
    result["longest_freeze_s"] = max(result.get("new_site", {}).get("max_gap_s", 0.0),
                                     result.get("run_all", {}).get("max_gap_s", 0.0))
    try:
        os.makedirs(os.path.dirname(RESULT), exist_ok=True)
        with open(RESULT, "w") as fh:
            json.dump(result, fh, indent=1, default=str)
    finally:
        summary = {k: result.get(k) for k in ("ok", "tets", "patches", "longest_freeze_s", "wall_s", "errors")}
        # FreeCAD's GUI redirects sys.stdout to its Report view: write to the process's stdout
        os.write(1, ("CITYSEAM_RESULT " + json.dumps(summary, default=str) + "\n").encode())
        os._exit(0 if result["ok"] else 1)
