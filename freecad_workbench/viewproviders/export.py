from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_Export"
    TASKPANEL = "export"
