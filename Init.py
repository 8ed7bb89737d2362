# CitySeam FreeCAD module, App-level initialisation (runs in FreeCAD and FreeCADCmd).
# It makes the library in <module folder>/lib importable as `cityseam` and registers the
# footprint import types. FreeCAD 0.20 executes this file without defining __file__, so the
# module folder is found on sys.path (FreeCAD puts every Mod folder there before running it).
import os
import sys

import FreeCAD


def _cityseam_module_dir():
    """The folder holding this Init.py and lib/cityseam (the checkout or the installed addon)."""
    candidates = []
    if "__file__" in globals():
        candidates.append(os.path.dirname(os.path.realpath(__file__)))
    candidates += [p for p in sys.path if p]
    candidates.append(os.path.join(FreeCAD.getUserAppDataDir(), "Mod", "CitySeam"))
    for cand in candidates:
        cand = os.path.realpath(cand)
        if (os.path.isfile(os.path.join(cand, "lib", "cityseam", "__init__.py"))
                and os.path.isdir(os.path.join(cand, "freecad_workbench"))):
            return cand
    return None


_CITYSEAM_DIR = _cityseam_module_dir()
if _CITYSEAM_DIR is None:
    FreeCAD.Console.PrintWarning("CitySeam: could not find the module folder (lib/cityseam); "
                                 "the workbench will not work\n")
else:
    # the library, then the pinned pip packages of `make setup` (shapely, mapbox_earcut, meshio, ...):
    # the checkout's .venv is made from the same /usr/bin/python3 FreeCAD runs on. Appended, so
    # FreeCAD's own modules and Debian's numpy keep precedence.
    _site = os.path.join(_CITYSEAM_DIR, ".venv", "lib", "python%d.%d" % sys.version_info[:2], "site-packages")
    for _p in (os.path.join(_CITYSEAM_DIR, "lib"), _CITYSEAM_DIR, _site):
        if os.path.isdir(_p) and _p not in sys.path:
            sys.path.append(_p)
    # Footprint files and CitySeam configs opened from File > Open / Import become a CitySeam site.
    FreeCAD.addImportType("CitySeam site config (*.toml)", "freecad_workbench.importer")
    FreeCAD.addImportType("CitySeam footprints (*.shp *.gpkg *.geojson *.pbf)", "freecad_workbench.importer")
