"""Footprints task panel: the attribute fields are offered from the footprint file itself."""
import os

from .base import TaskPanel as _Base


def attribute_names(path: str, layer: str = "") -> list:
    """Attribute names a footprint source offers (OSM: every tag seen); [] when it cannot be read
    (the stage itself reports the real read error)."""
    if not path or not os.path.exists(path):
        return []
    from cityseam.core.model import CitySeamError
    from cityseam.ingest.vector import source_fields
    try:
        return list(source_fields(path, layer))
    except CitySeamError:
        return []


class TaskPanel(_Base):
    TITLE = "Footprints"
    ICON = "CitySeam_ImportFootprints"

    def hints(self, obj):
        from cityseam import config
        names = attribute_names(obj.Path, obj.Layer)
        keys = [k for k in config.SCHEMA["footprints"] if k.endswith("_field")]  # every attribute key
        return {("footprints", k): names for k in keys} if names else {}

    def add_extras(self, settings):
        from PySide import QtGui
        obj = self.obj
        if obj.Input:
            settings.extra.addWidget(QtGui.QLabel(
                f"Last run: {obj.Input} read, {obj.Used} used, {obj.Repaired} repaired, {obj.Rejected} rejected."))
