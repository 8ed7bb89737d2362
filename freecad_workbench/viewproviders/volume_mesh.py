from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_VolumeMesh"
    TASKPANEL = "volume_mesh"

    def setup(self, vobj):
        vobj.ShapeColor = (0.78, 0.82, 0.90)  # boundary tets take their patch colour
