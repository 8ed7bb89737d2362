"""Helpers shared by the GUI scripts (they run inside FreeCAD under Xvfb)."""
import itertools
import time

import FreeCAD
import FreeCADGui


def pump(seconds=0.2, tick=0.02):
    """Let the event loop run for ``seconds`` (sleeping ``tick`` s between rounds)."""
    from PySide import QtGui
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        QtGui.QApplication.processEvents()
        time.sleep(tick)


def zoom_to(xmin, ymin, zmin, xmax, ymax, zmax, margin=60):
    """Zoom the 3D view onto a box (model coordinates), e.g. the buildings on the terrain."""
    view = FreeCADGui.ActiveDocument.ActiveView
    pts = [view.getPointOnScreen(FreeCAD.Vector(x, y, z))
           for x, y, z in itertools.product((xmin, xmax), (ymin, ymax), (zmin, zmax))]
    height = view.getSize()[1]
    xs, ys = [p[0] for p in pts], [height - p[1] for p in pts]  # screen points count y from the bottom
    view.boxZoom(XMin=int(min(xs)) - margin, YMin=int(min(ys)) - margin,
                 XMax=int(max(xs)) + margin, YMax=int(max(ys)) + margin)
    pump(0.3)
