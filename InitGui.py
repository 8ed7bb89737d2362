# CitySeam FreeCAD workbench registration (GUI). Everything heavy is imported on activation.
import FreeCADGui


class CitySeamWorkbench(FreeCADGui.Workbench):
    """Seamless terrain-and-building surfaces and CFD volume meshes from GIS data."""

    MenuText = "CitySeam"
    ToolTip = "Seamless, watertight terrain-and-building surfaces and CFD meshes from GIS footprints and DEMs"

    def __init__(self):
        import freecad_workbench
        self.__class__.Icon = freecad_workbench.icon("CitySeam")

    def Initialize(self):
        from freecad_workbench import commands, preferences
        commands.register()
        self.appendToolbar("CitySeam", commands.TOOLBAR)
        self.appendMenu("CitySeam", commands.MENU)
        preferences.register()

    def Activated(self):
        # after an Addon Manager install the pinned packages are not there until `make setup`
        import FreeCAD
        from freecad_workbench import deps
        gone = deps.missing()
        if not gone:
            return
        FreeCAD.Console.PrintWarning(deps.advice(gone) + "\n")
        if getattr(self.__class__, "_told", False):
            return
        self.__class__._told = True
        from PySide import QtGui
        box = QtGui.QMessageBox(QtGui.QMessageBox.Warning, "CitySeam", deps.advice(gone),
                                QtGui.QMessageBox.Ok, FreeCADGui.getMainWindow())
        box.setObjectName("CitySeamMissingPackages")
        box.setModal(False)
        box.show()  # not exec_(): FreeCAD keeps starting up

    def Deactivated(self):
        pass

    def ContextMenu(self, recipient):
        from freecad_workbench import commands
        self.appendContextMenu("CitySeam", commands.CONTEXT)

    def GetClassName(self):
        return "Gui::PythonWorkbench"


FreeCADGui.addWorkbench(CitySeamWorkbench())
