from .base import MeshViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_Domain"
    TASKPANEL = None

