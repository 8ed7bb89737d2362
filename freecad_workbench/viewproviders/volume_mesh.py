from .base import MeshViewProvider as _Base


class ViewProvider(_Base):
    """The volume mesh's boundary, faces coloured by patch, drawn with their edges so the cell
    sizes show (the tetrahedra themselves are in the object's VolumeData)."""

    ICON = "CitySeam_VolumeMesh"
    TASKPANEL = "volume_mesh"

    def setup(self, vobj):
        super().setup(vobj)
        modes = vobj.getEnumerationsOfProperty("DisplayMode") or []
        for mode in ("Flat Lines", "FlatLines"):
            if mode in modes:
                vobj.DisplayMode = mode
                break
        vobj.LineColor = (0.25, 0.25, 0.3)

    def claimChildren(self):
        """The Fem meshes made from this volume mesh (CitySeam > Make FEM mesh)."""
        obj = self.__dict__.get("Object")
        if obj is None:
            return []
        return [o for o in obj.InList if getattr(o, "CitySeamSource", None) is obj]
