"""Footprints task panel: the attribute fields are offered from the footprint file itself."""
import os

from .base import TaskPanel as _Base

FIELD_KEYS = ("height_field", "floors_field", "base_field", "base_floors_field", "id_field", "building_id_field")


def attribute_names(path: str, layer: str = "") -> list:
    """Attribute names of a vector file's (first or named) layer; [] when it cannot be read."""
    if not path or not os.path.exists(path):
        return []
    try:
        from osgeo import ogr
        ds = ogr.Open(path)
        if ds is None:
            return []
        lyr = ds.GetLayerByName(layer) if layer else ds.GetLayer(0)
        if lyr is None:
            return []
        defn = lyr.GetLayerDefn()
        return [defn.GetFieldDefn(i).GetName() for i in range(defn.GetFieldCount())]
    except Exception:  # the hint is a convenience; the stage reports real read errors
        return []


class TaskPanel(_Base):
    TITLE = "Footprints"
    ICON = "CitySeam_ImportFootprints"

    def hints(self, obj):
        names = attribute_names(obj.Path, obj.Layer)
        return {("footprints", k): names for k in FIELD_KEYS} if names else {}

    def add_extras(self, settings):
        from PySide import QtGui
        obj = self.obj
        if obj.Input:
            settings.extra.addWidget(QtGui.QLabel(
                f"Last run: {obj.Input} read, {obj.Used} used, {obj.Repaired} repaired, {obj.Rejected} rejected."))
