"""View providers of the CitySeam objects (imported only when FreeCAD.GuiUp)."""
