<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<package format="1" xmlns="https://wiki.freecad.org/Package_Metadata">
  <name>CitySeam</name>
  <description>Seamless, watertight terrain-and-building surfaces and tetrahedral CFD volume meshes from GIS footprints and DEMs (Camelli, Lien et al. 2012).</description>
  <version>0.1.0</version>
  <date>2026-12-12</date>
  <maintainer email="dev@cityseam.invalid">CitySeam developers</maintainer>
  <license file="LICENSE">LGPL-2.1-or-later</license>
  <url type="repository" branch="main">https://example.invalid/cityseam</url>
  <url type="readme">https://example.invalid/cityseam/README.md</url>
  <icon>freecad_workbench/icons/CitySeam.svg</icon>
  <depend>Part</depend>
  <depend>Mesh</depend>
  <depend>Fem</depend>
  <depend type="python">numpy</depend>
  <depend type="python">osgeo</depend>
  <depend type="python">shapefile</depend>
  <depend type="python">shapely</depend>
  <depend type="python">netgen</depend>
  <freecadmin>0.20.2</freecadmin>
  <content>
    <workbench>
      <name>CitySeam</name>
      <classname>CitySeamWorkbench</classname>
      <subdirectory>./</subdirectory>
      <icon>freecad_workbench/icons/CitySeam.svg</icon>
      <tag>GIS</tag>
      <tag>CFD</tag>
      <tag>mesh</tag>
    </workbench>
  </content>
</package>
