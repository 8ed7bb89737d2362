"""The CitySeam FreeCAD workbench: document objects, view providers, task panels and commands.

Layout (one noun per module through the roles, as FreeCAD's Fem does):

    objects/<noun>.py        App::FeaturePython proxies and make_<noun>() factories (no GUI imports)
    viewproviders/<noun>.py  view providers (attached only when FreeCAD.GuiUp)
    taskpanels/<noun>.py     task panels (property forms with in-place validation, worker panel)
    commands.py              the CitySeam_* commands (they go through FreeCADGui.doCommand)
    worker.py                runs library stages in a QThread with progress, log, timer and Cancel

The library (lib/cityseam) never imports anything from here.
"""
import os

MOD_DIR = os.path.dirname(os.path.dirname(os.path.realpath(__file__)))
ICON_DIR = os.path.join(MOD_DIR, "freecad_workbench", "icons")
MACRO_DIR = os.path.join(MOD_DIR, "macros")


def icon(name: str) -> str:
    """Absolute path of icons/<name>.svg (falls back to the workbench icon)."""
    path = os.path.join(ICON_DIR, name + ".svg")
    return path if os.path.exists(path) else os.path.join(ICON_DIR, "CitySeam.svg")
