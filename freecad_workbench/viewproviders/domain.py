from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_Domain"
    TASKPANEL = "domain"

    def setup(self, vobj):
        vobj.DisplayMode = "Wireframe"
        vobj.LineColor = (0.20, 0.40, 0.85)
        vobj.LineWidth = 2.0
