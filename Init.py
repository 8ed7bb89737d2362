# CitySeam FreeCAD module: App-level initialisation (runs in FreeCAD and FreeCADCmd).
# The library lives in lib/; make it importable as `cityseam` inside FreeCAD.
import os
import sys

import FreeCAD

_mod_dir = os.path.dirname(os.path.realpath(__file__)) if "__file__" in globals() else \
    os.path.join(FreeCAD.getUserAppDataDir(), "Mod", "CitySeam")
_lib = os.path.join(_mod_dir, "lib")
if os.path.isdir(_lib) and _lib not in sys.path:
    sys.path.append(_lib)
if _mod_dir not in sys.path:
    sys.path.append(_mod_dir)
