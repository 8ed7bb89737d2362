from .base import TaskPanel as _Base


class TaskPanel(_Base):
    TITLE = "Buildings"
    ICON = "CitySeam_Buildings"

    def add_extras(self, settings):
        from PySide import QtGui
        obj = self.obj
        if obj.Count:
            settings.extra.addWidget(QtGui.QLabel(
                f"Last run: {obj.Count} buildings, {obj.Clusters} clusters united, "
                f"{obj.FailedClusters} failed, {obj.Volume:,.0f} m³."))
