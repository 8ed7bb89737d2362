# CitySeam FreeCAD workbench registration (GUI). Commands are imported lazily on activation.
import FreeCADGui


class CitySeamWorkbench(FreeCADGui.Workbench):
    MenuText = "CitySeam"
    ToolTip = "Seamless terrain-and-building surfaces and CFD meshes from GIS data"

    def __init__(self):
        import os
        import FreeCAD
        base = os.path.join(FreeCAD.getUserAppDataDir(), "Mod", "CitySeam")
        for cand in (base, os.path.dirname(os.path.realpath(FreeCAD.__file__)) if hasattr(FreeCAD, "__file__") else base):
            icon = os.path.join(cand, "freecad_workbench", "icons", "CitySeam.svg")
            if os.path.exists(icon):
                self.__class__.Icon = icon
                break

    def Initialize(self):
        from freecad_workbench import commands
        self.appendToolbar("CitySeam", commands.TOOLBAR)
        self.appendMenu("CitySeam", commands.MENU)

    def GetClassName(self):
        return "Gui::PythonWorkbench"


FreeCADGui.addWorkbench(CitySeamWorkbench())
