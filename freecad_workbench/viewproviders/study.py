from .base import MeshViewProvider as _Base


class ViewProvider(_Base):
    """The comfort map: one square per grid cell at pedestrian height, coloured by class (FaceColors),
    drawn without edges and unlit-looking (two-sided light) so the legend's colours read true."""

    ICON = "CitySeam_Study"
    TASKPANEL = "study"

    def setup(self, vobj):
        super().setup(vobj)
        modes = vobj.getEnumerationsOfProperty("DisplayMode") or []
        if "Shaded" in modes:
            vobj.DisplayMode = "Shaded"
