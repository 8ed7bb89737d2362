"""File > Open / Import of CitySeam configs (.toml) and footprint files (registered in Init.py)."""
import os
import re

import FreeCAD

_HEIGHT_NAMES = re.compile(r"^(height|hgt|avght_m|avght|bldg_ht|building_height|h|z|elev_top|ht|max_height)$", re.I)
_FLOORS_NAMES = re.compile(r"^(floors|stories|storeys|levels|building_levels|num_floors|nfloors)$", re.I)


def guess_fields(names):
    """(height_field, floors_field) guessed from attribute names ('' when nothing fits)."""
    height = next((n for n in names if _HEIGHT_NAMES.match(n)), "")
    if not height:
        height = next((n for n in names if "height" in n.lower() or n.lower().endswith("ht_m")), "")
    floors = next((n for n in names if _FLOORS_NAMES.match(n)), "")
    return height, floors


def make_site_from_footprints(doc, path):
    """A site (preferences as defaults) with a Footprints object reading ``path``."""
    from freecad_workbench import preferences
    from freecad_workbench.objects import footprints, site
    from freecad_workbench.taskpanels.footprints import attribute_names

    seed = preferences.seed_values()
    height, floors = guess_fields(attribute_names(path))
    seed["footprints"] = {"path": os.path.abspath(path), "height_field": height, "floors_field": floors}
    out = preferences.get("OutputDir")
    seed["output"] = {"dir": out or os.path.join(os.path.dirname(os.path.abspath(path)), "out")}
    s = site.make_site(doc, seed=seed)
    s.Label = "Site " + os.path.splitext(os.path.basename(path))[0]
    return footprints.make_footprints(doc, s, seed=seed)


def _load(doc, filename):
    if filename.lower().endswith(".toml"):
        from freecad_workbench.objects import site
        objs = site.load_site(doc, filename, stages=("footprints", "buildings"))
        return objs["buildings"]
    return make_site_from_footprints(doc, filename)


def open(filename):  # noqa: A001  (FreeCAD's importer interface)
    name = re.sub(r"\W", "_", os.path.splitext(os.path.basename(filename))[0]) or "CitySeam"
    doc = FreeCAD.newDocument(name)
    _load(doc, filename)
    doc.recompute()


def insert(filename, docname):
    try:
        doc = FreeCAD.getDocument(docname)
    except NameError:
        doc = FreeCAD.newDocument(docname)
    _load(doc, filename)
    doc.recompute()
