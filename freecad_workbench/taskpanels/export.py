from .base import TaskPanel as _Base


class TaskPanel(_Base):
    TITLE = "Export"
    ICON = "CitySeam_Export"

    def add_extras(self, settings):
        from PySide import QtGui

        from freecad_workbench.objects import base
        site = base.find_site(self.obj)
        where = site.OutputDir if site is not None else "(no site)"
        label = QtGui.QLabel(f"Writes into the site's output folder: {where}\n"
                             "Formats: the site's building formats and the volume mesh's mesh formats.")
        label.setWordWrap(True)
        settings.extra.addWidget(label)
