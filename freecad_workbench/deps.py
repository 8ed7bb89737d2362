"""Which of the Python packages CitySeam needs are missing, and how to get them.

After an Addon Manager install (a plain copy of the repository into FreeCAD's Mod folder) the
pinned packages of requirements.txt are not there yet: the Addon Manager cannot install most of
them (netgen-mesher, shapely, ... are not on its allowed list) and would not pin them. ``make
setup`` in the module folder makes the .venv that Init.py puts on sys.path.
"""
import importlib.util
import os

# pip name -> import name, where they differ
IMPORT_NAMES = {"netgen-mesher": "netgen", "mapbox-earcut": "mapbox_earcut", "pyshp": "shapefile"}
ALWAYS = (("osgeo", "python3-gdal (apt)"), ("shapefile", "python3-pyshp (apt)"))


def module_dir() -> str:
    """The CitySeam module folder (the checkout or the installed addon)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def requirements(path: str = "") -> list[str]:
    """The pip names in requirements.txt, each once (versions, environment markers, comments and options
    stripped: a package pinned per Python version has one line per version)."""
    path = path or os.path.join(module_dir(), "requirements.txt")
    names = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.split("#", 1)[0].strip()
            if not line or line.startswith("-"):
                continue
            for i, c in enumerate(line):
                if c in " <>=~!;[":
                    line = line[:i]
                    break
            if line.strip() not in names:
                names.append(line.strip())
    return names


def missing(path: str = "") -> list[str]:
    """Packages that cannot be imported, as 'pip-name' or 'package (apt)', in requirements order."""
    out = []
    for name in requirements(path):
        mod = IMPORT_NAMES.get(name.lower(), name.replace("-", "_").lower())
        if importlib.util.find_spec(mod) is None:
            out.append(name)
    for mod, label in ALWAYS:
        if importlib.util.find_spec(mod) is None:
            out.append(label)
    return out


def advice(names: list[str]) -> str:
    """What a user should do about ``names`` (one paragraph, plain text)."""
    return (f"CitySeam needs Python packages that FreeCAD cannot import: {', '.join(names)}.\n"
            f"Install them with:\n    cd {module_dir()} && make setup\n"
            "(Debian/Ubuntu; it makes .venv with the pinned versions, which CitySeam loads at start-up), "
            "then restart FreeCAD.")
