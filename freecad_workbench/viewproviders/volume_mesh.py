from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_VolumeMesh"
    TASKPANEL = "volume_mesh"
