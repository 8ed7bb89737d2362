"""Access to FreeCAD's App-level OpenCASCADE (Part), the only FreeCAD the library uses.

Outside FreeCAD, Debian's FreeCAD library folder is put on sys.path first
(override with the CITYSEAM_FREECAD_LIB environment variable).
"""
from __future__ import annotations

import os
import sys

from .model import CitySeamError

FREECAD_LIB_DIRS = ("/usr/lib/freecad-python3/lib", "/usr/lib/freecad/lib", "/usr/local/lib/freecad/lib")


def part():
    """Return FreeCAD's Part module, importing FreeCAD if needed."""
    try:
        import Part  # noqa: F401  (inside FreeCAD, or already on the path)
        return Part
    except ImportError:
        pass
    candidates = [os.environ["CITYSEAM_FREECAD_LIB"]] if os.environ.get("CITYSEAM_FREECAD_LIB") else []
    candidates += [d for d in FREECAD_LIB_DIRS if os.path.isdir(d)]
    for d in candidates:
        if d not in sys.path:
            sys.path.append(d)
        try:
            import FreeCAD  # noqa: F401
            import Part
            return Part
        except ImportError:
            continue
    raise CitySeamError("FreeCAD (Part / OpenCASCADE) is not importable: install freecad-python3 "
                        "(make setup) or set CITYSEAM_FREECAD_LIB to FreeCAD's lib folder")


def app():
    """Return the FreeCAD App module."""
    part()
    import FreeCAD
    return FreeCAD
