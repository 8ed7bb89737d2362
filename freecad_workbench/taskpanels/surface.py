from .base import TaskPanel as _Base


class TaskPanel(_Base):
    TITLE = "Seamless surface"
    ICON = "CitySeam_Surface"
