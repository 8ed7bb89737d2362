from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_VolumeMesh"
    TASKPANEL = "volume_mesh"

    def setup(self, vobj):
        vobj.ShapeColor = (0.78, 0.82, 0.90)  # boundary tets take their patch colour

    def onChanged(self, vobj, prop):
        # the view drops the per-element colours when it rebuilds its material: set them again
        if prop in ("Transparency", "ShapeColor") and getattr(vobj, "ElementColor", None):
            colors = dict(vobj.ElementColor)
            vobj.ElementColor = {}
            vobj.ElementColor = colors
