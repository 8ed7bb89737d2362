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


def exit_headless(code: int) -> None:
    """End a headless (freecadcmd) macro now with exit status ``code``, output flushed first.

    The macros end with os._exit (FreeCADCmd would otherwise go on to its interactive prompt or lose
    the status). os._exit skips flushing: FreeCAD 1.0 writes Console messages through C stdio, which
    is block-buffered when stdout is a file or pipe, so without fflush they were lost.
    """
    import ctypes
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    try:
        ctypes.CDLL(None).fflush(None)  # fflush(NULL): every C stdio stream
    except (OSError, AttributeError):
        pass
    os._exit(code)


def icon(name: str) -> str:
    """Absolute path of icons/<name>.svg (falls back to the workbench icon)."""
    path = os.path.join(ICON_DIR, name + ".svg")
    return path if os.path.exists(path) else os.path.join(ICON_DIR, "CitySeam.svg")
