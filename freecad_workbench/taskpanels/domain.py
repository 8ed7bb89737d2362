from .base import TaskPanel as _Base


class TaskPanel(_Base):
    TITLE = "CFD domain"
    ICON = "CitySeam_Domain"
