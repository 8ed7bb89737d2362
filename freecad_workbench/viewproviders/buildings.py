from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_Buildings"
    TASKPANEL = "buildings"

    def setup(self, vobj):
        vobj.ShapeColor = (0.82, 0.80, 0.76)
        vobj.LineColor = (0.25, 0.25, 0.28)
