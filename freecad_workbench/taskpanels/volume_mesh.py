from .base import TaskPanel as _Base


class TaskPanel(_Base):
    TITLE = "Volume mesh"
    ICON = "CitySeam_VolumeMesh"
