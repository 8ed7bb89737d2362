from .base import TaskPanel as _Base


class TaskPanel(_Base):
    TITLE = "Site"
    ICON = "CitySeam_NewSite"
