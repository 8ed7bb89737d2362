from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_ImportFootprints"
    TASKPANEL = "footprints"

    def setup(self, vobj):
        vobj.ShapeColor = (0.96, 0.80, 0.45)
        vobj.LineColor = (0.55, 0.40, 0.10)
