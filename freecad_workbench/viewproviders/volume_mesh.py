from .base import MeshViewProvider as _Base

DEFAULT_HIDDEN = ("top",)  # new volume meshes open onto the city: the domain's lid is not drawn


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
        if "HiddenPatches" not in vobj.PropertiesList:
            vobj.addProperty("App::PropertyStringList", "HiddenPatches", "Display",
                             "patches not drawn, e.g. top to look into the domain (the tetrahedra, the "
                             "exports and the patch counts keep every patch)")
            vobj.HiddenPatches = list(DEFAULT_HIDDEN)  # onChanged hands it to the object's proxy

    def attach(self, vobj):
        # (FreeCAD calls attach as soon as vobj.Proxy is set, before setup adds HiddenPatches; a
        # document made before HiddenPatches existed has none and shows every patch)
        super().attach(vobj)
        proxy = getattr(vobj.Object, "Proxy", None)
        if proxy is not None:
            proxy.hidden = tuple(getattr(vobj, "HiddenPatches", ()) or ())

    def onChanged(self, vobj, prop):
        if prop != "HiddenPatches":
            return
        obj = vobj.Object
        proxy = getattr(obj, "Proxy", None)
        if proxy is None:
            return
        hidden = tuple(vobj.HiddenPatches)
        if getattr(obj, "Status", "") != "ok" or "Restore" in obj.State:
            proxy.hidden = hidden  # the next recompute or restore shows it
            return
        if hidden != tuple(proxy.hidden):
            proxy.show(obj, hidden)

    def claimChildren(self):
        """The Fem meshes made from this volume mesh (CitySeam > Make FEM mesh)."""
        obj = self.__dict__.get("Object")
        if obj is None:
            return []
        return [o for o in obj.InList if getattr(o, "CitySeamSource", None) is obj]
