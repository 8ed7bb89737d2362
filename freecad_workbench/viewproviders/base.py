"""Shared view provider: icon, double-click opens the noun's task panel, report in the context menu."""
import importlib

import FreeCAD
import FreeCADGui

import freecad_workbench


class ViewProvider:
    ICON = "CitySeam"
    TASKPANEL = None  # freecad_workbench.taskpanels.<module> with a TaskPanel class

    def __init__(self, vobj):
        vobj.Proxy = self
        self.setup(vobj)

    def setup(self, vobj):
        """Set the initial look (called once, on creation)."""

    def attach(self, vobj):
        self.ViewObject = vobj
        self.Object = vobj.Object

    def getIcon(self):
        return freecad_workbench.icon(self.ICON)

    def updateData(self, obj, prop):
        pass

    def onChanged(self, vobj, prop):
        pass

    def doubleClicked(self, vobj):
        if self.TASKPANEL is None:
            return False
        if FreeCADGui.Control.activeDialog():
            FreeCAD.Console.PrintWarning("CitySeam: close the open task panel first\n")
            return True
        vobj.Document.setEdit(vobj.Object.Name)
        return True

    def setEdit(self, vobj, mode=0):
        if self.TASKPANEL is None or mode != 0:
            return False
        module = importlib.import_module(f"freecad_workbench.taskpanels.{self.TASKPANEL}")
        FreeCADGui.Control.showDialog(module.TaskPanel(vobj.Object))
        return True

    def unsetEdit(self, vobj, mode=0):
        if mode != 0:
            return False
        FreeCADGui.Control.closeDialog()
        return True

    def setupContextMenu(self, vobj, menu):
        from PySide import QtGui
        obj = vobj.Object
        if self.TASKPANEL is not None:
            action = QtGui.QAction(QtGui.QIcon(self.getIcon()), "Edit settings...", menu)
            action.triggered.connect(lambda: vobj.Document.setEdit(obj.Name))
            menu.addAction(action)
        report = QtGui.QAction("Show CitySeam report...", menu)
        report.triggered.connect(lambda: FreeCADGui.runCommand("CitySeam_QualityReport"))
        menu.addAction(report)

    def __getstate__(self):
        return None

    def __setstate__(self, state):
        return None

    def dumps(self):
        return None

    def loads(self, state):
        return None


class MeshViewProvider(ViewProvider):
    """For Mesh::FeaturePython results: faces coloured by patch from the object's FaceColors."""

    def setup(self, vobj):
        vobj.Lighting = "Two side"
        vobj.Coloring = True

    def updateData(self, obj, prop):
        if prop in ("FaceColors", "Mesh"):
            self.recolor()

    def onChanged(self, vobj, prop):
        # the per-face colours are lost when the view rebuilds the material (hidden, transparency...)
        if prop in ("Visibility", "Transparency", "ShapeColor", "DisplayMode") and vobj.Visibility:
            self.recolor()

    def recolor(self):
        """Re-read the object's FaceColors (Coloring picks up its PropertyColorList); the view
        does not keep them while hidden or after the mesh changed."""
        vobj = self.__dict__.get("ViewObject")
        obj = self.__dict__.get("Object")
        if vobj is None or obj is None or "FaceColors" not in obj.PropertiesList:
            return
        if len(obj.FaceColors) != obj.Mesh.CountFacets:
            return
        vobj.Coloring = False
        vobj.Coloring = bool(obj.FaceColors)
