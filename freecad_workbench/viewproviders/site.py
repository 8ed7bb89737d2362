from .base import ViewProvider as _Base


class ViewProvider(_Base):
    ICON = "CitySeam_NewSite"
    TASKPANEL = "site"

    def claimChildren(self):
        from freecad_workbench.objects import base
        obj = self.__dict__.get("Object")
        if obj is None or not isinstance(getattr(obj, "Proxy", None), base.StageProxy):
            return []
        return base.site_members(obj)
