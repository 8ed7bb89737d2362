"""The run configuration (TOML): schema, defaults and up-front validation.

Every problem is collected and reported at once, naming the key, the value and what is
allowed; unknown keys are errors. Paths are resolved relative to the config file.
"""
from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Optional

import tomllib

from cityseam.core.model import CitySeamError


class ConfigError(CitySeamError):
    """One or more problems in a configuration; ``problems`` lists them all."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = problems
        lines = "\n".join(f"  - {p}" for p in problems)
        super().__init__(f"{source}: {len(problems)} problem(s) in the configuration:\n{lines}")


@dataclass(frozen=True)
class Key:
    """One configuration key: its type, default and constraint."""

    kind: str  # "str" | "float" | "int" | "bool" | "path" | "list[str]" | "list[float]" | "list[int]" | "list[path]"
    #            | "bbox" | "float?" | "point" | "table" | "list[table]" (their keys: ``items``)
    default: Any
    doc: str
    choices: Optional[Sequence] = None  # a tuple, or RegistryNames (read when validating)
    check: Optional[Callable[[Any], Optional[str]]] = None  # returns a message if invalid
    items: Optional[dict] = None  # "table" / "list[table]": the keys of the (inline) table(s), Key by name


def _positive(v):
    return None if v > 0 else "must be > 0"


def _non_negative(v):
    return None if v >= 0 else "must be >= 0"


def _fraction(v):
    return None if 0 < v < 1 else "must be between 0 and 1 (exclusive)"


def _angle(v):
    return None if 0 <= v <= 360 else "must be between 0 and 360 degrees"


def _precision(v):
    return _positive(v) or (None if v >= 1e-6 else "must be >= 1e-6 (m)")


ELEVATIONS = (-12_000.0, 9_000.0)  # plausible on Earth (m); cityseam.ingest.dem.ELEVATION_RANGE for DEMs


def _elevation(v):
    lo, hi = ELEVATIONS
    return None if lo <= v <= hi else f"must be a plausible elevation on Earth, {lo:g} .. {hi:g} m"


def _patch_word(v):
    """A land-cover class name: the end of its patch name terrain_<name> (OpenFOAM words, file names)."""
    import re

    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,40}", v or ""):
        return "must be a word of letters, digits and _ starting with a letter (at most 41 characters)"
    return None


def _file_stem(v):
    """[project] name: the stem of every output file name, inside the output folder."""
    if v in (".", ".."):
        return "must be a file-name stem, not '.' or '..'"
    if "/" in v or "\\" in v:
        return "must be a file-name stem without / or \\ (the outputs are written into the output folder)"
    if not v.isprintable():
        return "must be printable (no control characters)"
    if len(v.encode("utf-8")) > 200:
        return "must be at most 200 bytes long in UTF-8 (file names add suffixes to it)"
    return None


SIZE_KEYS = (("terrain", "near_edge"), ("terrain", "max_edge"), ("mesh", "building_size"), ("mesh", "terrain_size"),
             ("mesh", "max_size"))
"""Sizes (m) that must be at least MIN_SIZE_PRECISIONS x [project] precision: a shorter edge spans
too few cells of the snap grid to keep its shape (near_edge = 1e-9 asked for a 1.16 TiB allocation)."""
MIN_SIZE_PRECISIONS = 10


def _percentile(v):
    return None if 0 <= v <= 100 else "must be a percentile, 0 .. 100"


def _classes(v):
    return None if all(0 <= c <= 255 for c in v) else "must be ASPRS classification codes, 0 .. 255"


def _classes_nonempty(v):
    return _classes(v) or (None if v else "must name at least one class")


def _angles(v):
    return None if all(0 <= a < 360 for a in v) and len(set(v)) == len(v) else \
        "must be distinct angles in [0, 360) degrees"


class RegistryNames(Sequence):
    """The names in a registry (:mod:`cityseam.core.registry`), read when asked for, not at import.

    ``RegistryNames("cityseam.union", "UNION_ENGINES")`` gives a key's choices without importing the
    engines or writers with the configuration module; ``first`` are names the key allows before the
    registry's (e.g. "auto"). A Sequence: ``in``, ``list()``, ``len()`` and indexing.
    """

    def __init__(self, module: str, registry: str, first: tuple = ()):
        self.module, self.registry, self.first = module, registry, tuple(first)

    def _names(self) -> tuple:
        import importlib

        return self.first + getattr(importlib.import_module(self.module), self.registry).names()

    def __getitem__(self, i):
        return self._names()[i]

    def __len__(self) -> int:
        return len(self._names())

    def __contains__(self, name) -> bool:
        return name in self._names()

    def __repr__(self) -> str:
        return f"RegistryNames({self.module}.{self.registry}: {list(self)})"


UNION_ENGINES = RegistryNames("cityseam.union", "UNION_ENGINES")
MESH_ENGINES = RegistryNames("cityseam.volume.mesh", "MESH_ENGINES", first=("auto",))
FORMATS_BUILDINGS = RegistryNames("cityseam.export.buildings", "BUILDING_FORMATS")
FORMATS_MESH = RegistryNames("cityseam.export.mesh", "MESH_FORMATS")
FORMATS_SURFACE = RegistryNames("cityseam.export.surface", "SURFACE_FORMATS")

SCHEMA: dict[str, dict[str, Key]] = {
    "project": {
        "name": Key("str", "", "a name for the site, the stem of the output file names (defaults to the config "
                    "file's stem); non-ASCII letters are kept", check=_file_stem),
        "crs": Key("str", "", "target projected CRS, e.g. EPSG:26914; default: the source CRS if projected, else the local UTM zone"),
        "precision": Key("float", 0.001, "snap grid (m) for all geometry", check=_precision),
    },
    "footprints": {
        "path": Key("path", None, "footprint file (shapefile, GeoPackage, GeoJSON, OSM PBF, any OGR source)"),
        "layer": Key("str", "", "layer name for multi-layer sources"),
        "crs": Key("str", "", "CRS to assign when the file has none (never assumed silently)"),
        "height_field": Key("str", "", "attribute holding the height (top above ground)"),
        "height_scale": Key("float", 1.0, "factor applied to heights (0.3048 for feet)", check=_positive),
        "floors_field": Key("str", "", "fallback: attribute holding the number of floors"),
        "floor_height": Key("float", 3.0, "metres per floor for floors_field", check=_positive),
        "default_height": Key("float", 0.0, "height when none is found; 0 rejects such features", check=_non_negative),
        "base_field": Key("str", "", "attribute holding the height above ground where a part starts"),
        "base_floors_field": Key("str", "", "fallback for base_field: floors below the part (OSM building:min_level) x floor_height"),
        "ground_field": Key("str", "", "attribute with the ground elevation (m a.s.l.) that the absolute fields refer to"),
        "top_absolute_field": Key("str", "", "fallback height source: absolute top elevation (m a.s.l.) minus ground_field"),
        "base_absolute_field": Key("str", "", "fallback base source: absolute underside elevation (m a.s.l.) minus ground_field"),
        "id_field": Key("str", "", "attribute used as the feature id in reports (default: the record number / OSM id)"),
        "building_id_field": Key("str", "", "attribute grouping several polygons into one building"),
        "clip": Key("bbox", [], "optional [xmin, ymin, xmax, ymax] in the target CRS"),
        "ground_reference": Key("str", "min", "roof = ground under the footprint + height", choices=("min", "mean", "max", "centroid")),
        "simplify": Key("float", 0.1, "outline vertices whose removal moves the outline less than this (m) are "
                        "dropped (Douglas-Peucker; vertices near other parts stay); 0 = off", check=_non_negative),
        "snap_gap": Key("float", 0.05, "ground-standing parts closer than this (m) without touching are snapped "
                        "together (the gap cannot be meshed or resolved); 0 = off", check=_non_negative),
        "fill_wedge_angle": Key("float", 10.0, "terrain wedges sharper than this (deg) where ground-standing parts touch "
                                "are filled at their tip (no mesher can fill them with good triangles); 0 = off",
                                check=_non_negative),
        "fill_wedge_width": Key("float", 0.5, "a filled wedge tip ends where the wedge is this wide (m)", check=_positive),
        "heights": Key("str", "field", "where building heights come from: field (the height attributes above), lidar "
                       "(measured from the [lidar] point clouds) or raster (from the [raster] DSM/DTM pair); a "
                       "footprint that cannot be measured falls back to the attributes or default_height",
                       choices=("field", "lidar", "raster")),
    },
    "lidar": {
        "path": Key("list[path]", [], "LAS/LAZ point clouds ([footprints] heights = \"lidar\")"),
        "crs": Key("str", "", "CRS to assign to files whose header declares none (AHN: EPSG:28992)"),
        "percentile": Key("float", 70.0, "roof height = this percentile (0-100) of the roof points' z inside a "
                          "footprint (70: 3DBAG's LoD1.2)", check=_percentile),
        "classes": Key("list[int]", [6], "ASPRS classes of roof points (6 = building); [] = every point that is "
                       "not ground (ground_classes) or noise (7, 18)", check=_classes),
        "ground_classes": Key("list[int]", [2, 9], "ASPRS classes of ground points (2 ground, 9 water), whose median "
                              "1-3 m around a footprint is its ground", check=_classes_nonempty),
        "min_points": Key("int", 10, "fewest roof points inside a footprint; fewer fall back to the height "
                          "attributes or default_height", check=_positive),
    },
    "raster": {
        "dsm": Key("path", "", "surface model raster (any GDAL raster, [footprints] heights = \"raster\")"),
        "dtm": Key("path", "", "terrain model raster (any GDAL raster)"),
        "crs": Key("str", "", "CRS to assign to rasters that declare none"),
        "percentile": Key("float", 70.0, "roof height = this percentile (0-100) of the DSM cells inside a footprint",
                          check=_percentile),
        "min_cells": Key("int", 10, "fewest DSM cell centres inside a footprint; fewer fall back to the height "
                         "attributes or default_height", check=_positive),
    },
    "buildings": {
        "source": Key("str", "footprints", "where the buildings come from: footprints (the [footprints] file, extruded) "
                      "or model (the [model] 3D city model: CityJSON or CityGML, LoD2 roofs kept)",
                      choices=("footprints", "model")),
        "engine": Key("str", "walk", "union engine", choices=UNION_ENGINES),
        "non_manifold": Key("str", "bridge", "where parts or buildings meet only along an edge or at a point: bridge "
                            "(joined by a bridge bridge_width wide: a surface every mesher accepts) or separate (kept "
                            "apart: exact, but the volume meshers fail there)", choices=("separate", "bridge")),
        "bridge_width": Key("float", 0.0, "width (m) of those bridges; 0 = 0.5 x [terrain] near_edge (the outline's "
                            "edge length: the bridge's walls then take triangles of about the size around them; "
                            "a width of a few grid steps forces tiny ones); at least 20 x [project] precision",
                            check=_non_negative),
    },
    "model": {
        "path": Key("path", "", "3D city model ([buildings] source = \"model\"): CityJSON (.json, 1.x, 2.0; 0.8 and "
                    "0.9 upgraded on read) or CityGML 1.0/2.0 (.gml, .xml)"),
        "lod": Key("str", "", "level of detail to use, e.g. \"2.2\" or \"2\" (which also takes 2.x); default: the "
                   "highest each building has"),
        "crs": Key("str", "", "CRS to assign when the model declares none (Den Haag's CityJSON 0.8: EPSG:7415)"),
    },
    "terrain": {
        "dem": Key("path", "", "DEM raster (ESRI ARC Grid, ASCII grid, GeoTIFF, any GDAL raster); omit for flat ground"),
        "band": Key("int", 1, "raster band", check=_positive),
        "crs": Key("str", "", "CRS to assign when the raster has none"),
        "flat_elevation": Key("float", 0.0, "ground elevation (m) when no DEM is given", check=_elevation),
        "near_edge": Key("float", 2.0, "target edge length (m) along building outlines", check=_positive),
        "max_edge": Key("float", 50.0, "largest terrain edge (m), far from buildings", check=_positive),
        "grading": Key("float", 0.3, "how fast sizes grow away from buildings", check=_fraction),
        "triangulator": Key("str", "cdt", "2D mesher of the terrain and building faces: cdt (constrained Delaunay, "
                            "refined and smoothed; fast) or netgen (Netgen 2D)", choices=("cdt", "netgen")),
        "margin": Key("float", 50.0, "terrain extent beyond the buildings (m) when no domain is set", check=_non_negative),
        "outside": Key("str", "extend", "where the DEM does not cover the terrain extent: extend (the ground continues "
                       "from the DEM's edge values and eases into the domain's flat ring; the report gives the "
                       "covered fractions and warns of buildings on extended ground) or error",
                       choices=("extend", "error")),
    },
    "domain": {
        "enabled": Key("bool", True, "close the domain and build the volume mesh"),
        "guideline": Key("str", "cost732", "domain sizing guideline", choices=("cost732", "aij", "manual")),
        "wind_from": Key("float", 180.0, "degrees clockwise from north the wind comes from", check=_angle),
        "shape": Key("str", "rectangle", "domain shape", choices=("rectangle", "round")),
        "inlet": Key("float", 5.0, "inlet distance in multiples of H (manual)", check=_non_negative),
        "outlet": Key("float", 15.0, "outlet distance in multiples of H (manual)", check=_non_negative),
        "lateral": Key("float", 5.0, "lateral distance in multiples of H (manual)", check=_non_negative),
        "top": Key("float", 5.0, "top distance above the tallest building in multiples of H (manual)", check=_positive),
        "max_blockage": Key("float", 0.03, "largest allowed blockage ratio", check=_fraction),
        "flat_margin": Key("float", 0.0, "width (m) of the flat ring at the edge; 0 = automatic", check=_non_negative),
        "patch_per_building": Key("bool", False, "one patch per building instead of one 'buildings' patch"),
        "terrain_height": Key("float", 0.0, "terrain-only sites (no [footprints]): the height scale H (m) that the "
                              "guideline distances are multiples of, measured from the DEM's extent; 0 = the "
                              "terrain's relief (the DEM's highest minus its lowest value)", check=_non_negative),
    },
    "mesh": {
        "engine": Key("str", "auto", "volume mesher: auto (Gmsh's HXT, or Netgen when boundary_layers > 0), "
                      "gmsh, netgen, or snappy (hex-dominant, OpenFOAM's snappyHexMesh)", choices=MESH_ENGINES),
        "building_size": Key("float", 2.0, "cell size (m) on buildings", check=_positive),
        "terrain_size": Key("float", 5.0, "cell size (m) on the terrain", check=_positive),
        "max_size": Key("float", 60.0, "largest cell size (m)", check=_positive),
        "grading": Key("float", 0.3, "growth rate of cell sizes", check=_fraction),
        "boundary_layers": Key("int", 0, "prism layers on terrain and buildings", check=_non_negative),
        "first_layer": Key("float", 0.2, "first boundary-layer height (m)", check=_positive),
        "processors": Key("int", 1, "MPI ranks of snappyHexMesh (engine = \"snappy\"): decomposePar with scotch, "
                          "mpirun -np N, reconstructParMesh; 1 runs it serially", check=_positive),
        "optimize_steps": Key("int", 3, "Netgen volume optimisation steps", check=_non_negative),
        "threads": Key("int", 1, "mesher threads (Netgen: 2 gave no speed-up here and crashed once; Gmsh: 2 were "
                           "slower on 2 cores; see bench/README.md)", check=_positive),
        "cells": Key("str", "tet", "cell shape of the OpenFOAM outputs: tet (the mesher's tetrahedra) or poly (their "
                     "polyhedral dual made by OpenFOAM's polyDualMesh: fewer cells; the openfoam format and the case "
                     "only, the other formats keep the tetrahedra)", choices=("tet", "poly")),
        "formats": Key("list[str]", ["openfoam", "vtu"], "mesh export formats (default: the OpenFOAM polyMesh and "
                       "VTU for ParaView; fluent, gmsh, stl, step and vol on request)", choices=FORMATS_MESH),
    },
    "case": {
        "enabled": Key("bool", True, "write a ready-to-run OpenFOAM case"),
        "u_ref": Key("float", 2.0, "reference wind speed (m/s) at z_ref", check=_positive),
        "z_ref": Key("float", 10.0, "reference height (m)", check=_positive),
        "z0": Key("float", 0.1, "aerodynamic roughness length (m)", check=_positive),
        "z0_from": Key("str", "landcover", "the inlet profile's z0: \"landcover\" = with [landcover] classes, the "
                       "area-weighted logarithmic mean of the ground patches' z0 in the upwind third of the domain "
                       "(the terrain's is [case] z0), \"config\" = [case] z0", choices=("landcover", "config")),
        "source": Key("point", [], "tracer release point [x, y, z] in the target CRS; default: upwind of the centre"),
        "iterations": Key("int", 500, "simpleFoam iterations in the case", check=_positive),
        "processors": Key("int", 1, "MPI ranks per case: > 1 writes system/decomposeParDict (scotch) and a parallel "
                          "Allrun (decomposePar, mpirun -np N simpleFoam -parallel, reconstructPar)", check=_positive),
    },
    "study": {
        "directions": Key("list[float]", [], "wind directions (degrees clockwise from north, where the wind comes "
                          "from) of a wind-rose study: one OpenFOAM case each in DIR/study/dir_NNN", check=_angles),
        "sectors": Key("int", 0, "instead of directions: N equal sectors starting at 0 (12 gives 0, 30, ..., 330); "
                       "0 = no study", check=_non_negative),
        "height": Key("float", 1.5, "pedestrian height (m) above the terrain of the comfort maps", check=_positive),
        "resolution": Key("float", 2.0, "grid spacing (m) of the comfort maps", check=_positive),
        "climate": Key("path", "", "wind climate CSV (direction, frequency, c, k per sector; see cityseam.study."
                       "climate); with it `cityseam solve` ends with the comfort maps"),
    },
    "landcover": {
        "path": Key("path", "", "land-cover polygons (any OGR source: GeoPackage, shapefile, the Dutch BGT, OSM "
                    "landuse areas); each class of [[landcover.classes]] becomes its own terrain patch"),
        "crs": Key("str", "", "CRS to assign when the source has none"),
        "default_class": Key("str", "default", "the name, in the report, of the terrain no class covers: it stays "
                             "the patch terrain, with [case] z0"),
        "snap": Key("float", 0.0, "class edges closer than this (m) to a building outline, the domain edge or "
                    "another class's edge are snapped onto it, and class parts narrower than it are merged into "
                    "their surroundings (no slivers); 0 = 0.25 x [terrain] near_edge", check=_non_negative),
        "classes": Key("list[table]", [], "the classes, highest priority first where their polygons overlap: "
                       "[[landcover.classes]] name, layer, where, z0, flatten, canopy", items={
                           "name": Key("str", None, "the class's name: its patch is terrain_<name>",
                                       check=lambda v: _patch_word(v)),
                           "layer": Key("str", "", "layer of the source (default: its first)"),
                           "where": Key("str", "", "OGR SQL attribute filter, e.g. \"class = 'loofbos'\""),
                           "z0": Key("float", None, "aerodynamic roughness length (m) of the class's patch",
                                     check=_positive),
                           "flatten": Key("bool", False, "the class's ground is made level at its lowest point "
                                          "(water), or at level"),
                           "level": Key("list[float]", [], "with flatten: [z], the elevation (m, the DEM's heights) "
                                        "of the level surface; [] = the lowest ground over the class",
                                        check=lambda v: None if len(v) <= 1 else "must be [] or [z]"),
                           "canopy": Key("table", {}, "a tree canopy over the class: a porous zone between base "
                                         "and height above the terrain", items={
                                             "height": Key("float", None, "canopy top above the terrain (m)",
                                                           check=_positive),
                                             "base": Key("float", 0.0, "canopy bottom above the terrain (m)",
                                                         check=_non_negative),
                                             "leaf_area_density": Key("float", None, "leaf area density LAD "
                                                                      "(m^2/m^3)", check=_positive),
                                             "drag": Key("float", 0.2, "leaf drag coefficient Cd", check=_positive),
                                         }),
                       }),
    },
    "output": {
        "dir": Key("path", "out", "output folder"),
        "formats": Key("list[str]", ["step", "stl", "obj"], "building export formats", choices=FORMATS_BUILDINGS),
        "surface_formats": Key("list[str]", ["stl_binary", "vtu"], "seamless-surface formats: stl_binary "
                               "(surface_binary.stl, float32, 50 bytes a triangle), vtu (surface.vtu, with Qt and "
                               "patch ids); on request stl (surface.stl, ASCII, about 4x the binary's size), obj "
                               "(surface.obj, a group per patch) and step (the terrain as a shell and the buildings "
                               "as named solids, for Fluent, CFX and STAR-CCM+)", choices=FORMATS_SURFACE),
    },
}


class Config:
    """A validated configuration: ``cfg["footprints"]["path"]``, plus where it came from."""

    def __init__(self, data: dict, source: str, base_dir: str):
        self.data = data
        self.source = source
        self.base_dir = base_dir

    def __getitem__(self, section: str) -> dict:
        return self.data[section]

    @property
    def name(self) -> str:
        return self.data["project"]["name"] or os.path.splitext(os.path.basename(self.source))[0]

    def has_terrain(self) -> bool:
        return bool(self.data["terrain"]["dem"])

    def terrain_only(self) -> bool:
        """A terrain-only site: a [terrain] dem and no buildings (no [footprints] path, no [model])."""
        return not self.data["footprints"]["path"] and self.data["buildings"].get("source", "footprints") != "model"

    def to_dict(self) -> dict:
        return copy.deepcopy(self.data)


def _check_value(section: str, name: str, key: Key, value: Any, base_dir: str, problems: list[str]):
    where = f"[{section}] {name} = {value!r}"
    kind = key.kind
    if kind in ("str", "path"):
        if not isinstance(value, str):
            problems.append(f"{where}: must be a string")
            return None
        if "\0" in value:
            problems.append(f"{where}: must not contain a NUL character")
            return None
        if kind == "path" and value:
            value = os.path.normpath(os.path.join(base_dir, os.path.expanduser(value)))
    elif kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{where}: must be a number")
            return None
        if not math.isfinite(value):
            problems.append(f"{where}: must be a finite number")
            return None
        value = float(value)
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            problems.append(f"{where}: must be a whole number")
            return None
    elif kind == "bool":
        if not isinstance(value, bool):
            problems.append(f"{where}: must be true or false")
            return None
    elif kind == "list[str]":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            problems.append(f"{where}: must be a list of strings")
            return None
        bad = [v for v in value if key.choices and v not in key.choices]
        if bad:
            problems.append(f"{where}: unknown {bad}; allowed: {list(key.choices)}")
            return None
        return list(value)
    elif kind in ("list[int]", "list[path]"):
        ok = (lambda v: isinstance(v, int) and not isinstance(v, bool)) if kind == "list[int]" else \
            (lambda v: isinstance(v, str) and v and "\0" not in v)
        if not isinstance(value, list) or not all(ok(v) for v in value):
            what = "whole numbers" if kind == "list[int]" else "file paths"
            problems.append(f"{where}: must be a list of {what}")
            return None
        if kind == "list[path]":
            value = [os.path.normpath(os.path.join(base_dir, os.path.expanduser(v))) for v in value]
    elif kind == "list[float]":
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
            problems.append(f"{where}: must be a list of numbers")
            return None
        value = [float(v) for v in value]
    elif kind in ("bbox", "point"):
        n = 4 if kind == "bbox" else 3
        if not isinstance(value, list) or (value and (len(value) != n or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))):
            problems.append(f"{where}: must be [] or a list of {n} numbers")
            return None
        if not all(math.isfinite(v) for v in value):
            problems.append(f"{where}: must be [] or a list of {n} finite numbers")
            return None
        value = [float(v) for v in value]
        if kind == "bbox" and value and not (value[0] < value[2] and value[1] < value[3]):
            problems.append(f"{where}: must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax")
            return None
        return value
    elif kind in ("table", "list[table]"):
        many = kind == "list[table]"
        tables = value if many else [value]
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            problems.append(f"{where}: must be {'an array of tables' if many else 'a table'}")
            return None
        out = []
        for i, t in enumerate(tables):
            label = f"{section}.{name}[{i}]" if many else f"{section}.{name}"
            out.append(_check_table(label, key.items, t, base_dir, problems))
        if any(o is None for o in out):
            return None
        return out if many else out[0]
    if key.choices and value not in key.choices:
        problems.append(f"{where}: allowed values are {list(key.choices)}")
        return None
    if key.check:
        msg = key.check(value)
        if msg:
            problems.append(f"{where}: {msg}")
            return None
    return value


def _check_table(label: str, schema: dict, table: dict, base_dir: str, problems: list[str]) -> Optional[dict]:
    """One (inline) table of a "table" / "list[table]" key: every key known and checked, the defaults
    filled in, keys without a default (None) required; None when it has problems (listed)."""
    n = len(problems)
    out = {k: copy.deepcopy(key.default) for k, key in schema.items()}
    if not table and all(key.default is not None for key in schema.values()):
        return {}  # an empty optional table (canopy = {}): none
    for k, v in table.items():
        key = schema.get(k)
        if key is None:
            problems.append(f"[{label}] {k}: unknown key; allowed: {sorted(schema)}")
            continue
        checked = _check_value(label, k, key, v, base_dir, problems)
        if checked is not None:
            out[k] = checked
    for k, key in schema.items():
        if key.default is None and k not in table:
            problems.append(f"[{label}] {k}: required")
    return out if len(problems) == n else None


def defaults() -> dict:
    """The default value of every key (footprints.path has none)."""
    return {s: {k: copy.deepcopy(key.default) for k, key in keys.items()} for s, keys in SCHEMA.items()}


def from_dict(raw: dict, source: str = "<config>", base_dir: str = ".") -> Config:
    """Validate a configuration given as nested dicts (as parsed from TOML)."""
    problems: list[str] = []
    data = defaults()
    if not isinstance(raw, dict):
        raise ConfigError(source, ["the configuration must be a table"])
    for section, values in raw.items():
        if section not in SCHEMA:
            problems.append(f"[{section}]: unknown section; allowed: {list(SCHEMA)}")
            continue
        if not isinstance(values, dict):
            problems.append(f"[{section}]: must be a table")
            continue
        for name, value in values.items():
            key = SCHEMA[section].get(name)
            if key is None:
                problems.append(f"[{section}] {name}: unknown key; allowed: {sorted(SCHEMA[section])}")
                continue
            checked = _check_value(section, name, key, value, base_dir, problems)
            if checked is not None:
                data[section][name] = checked
    for section in data:
        for name, key in SCHEMA[section].items():
            if key.kind == "path" and data[section][name] and name not in raw.get(section, {}):
                data[section][name] = os.path.normpath(os.path.join(base_dir, data[section][name]))
    fp = data["footprints"]
    if data["buildings"]["source"] == "model":
        mp = data["model"]["path"]
        if not mp:
            problems.append("[buildings] source = \"model\": give [model] path (a CityJSON or CityGML file)")
        elif not os.path.exists(mp):
            problems.append(f"[model] path = {raw.get('model', {}).get('path')!r}: file not found ({mp})")
    if not fp["path"]:
        if not data["terrain"]["dem"] and data["buildings"]["source"] != "model":
            problems.append("[footprints] path: required (the footprint file), unless [terrain] dem is given "
                            "(a terrain-only site)")
    elif not os.path.exists(fp["path"]):
        problems.append(f"[footprints] path = {raw.get('footprints', {}).get('path')!r}: file not found ({fp['path']})")
    if fp["path"] and fp["heights"] == "field" and not (fp["height_field"] or fp["floors_field"]
                                                         or fp["default_height"] > 0):
        problems.append("[footprints]: give height_field, floors_field or a default_height > 0, "
                        "otherwise no building has a height")
    if fp["heights"] == "lidar":
        if not data["lidar"]["path"]:
            problems.append("[footprints] heights = \"lidar\": give [lidar] path (LAS/LAZ files)")
        for given, p in zip(raw.get("lidar", {}).get("path", []) or [], data["lidar"]["path"]):
            if not os.path.exists(p):
                problems.append(f"[lidar] path: {given!r}: file not found ({p})")
    if fp["heights"] == "raster":
        for name in ("dsm", "dtm"):
            p = data["raster"][name]
            if not p:
                problems.append(f"[footprints] heights = \"raster\": give [raster] {name}")
            elif not os.path.exists(p):
                problems.append(f"[raster] {name} = {raw.get('raster', {}).get(name)!r}: file not found ({p})")
    dem = data["terrain"]["dem"]
    if dem and not os.path.exists(dem):
        problems.append(f"[terrain] dem = {raw.get('terrain', {}).get('dem')!r}: file not found ({dem})")
    floor = MIN_SIZE_PRECISIONS * data["project"]["precision"]
    for section, name in SIZE_KEYS:
        if data[section][name] < floor:
            problems.append(f"[{section}] {name} = {data[section][name]!r}: must be at least {MIN_SIZE_PRECISIONS} x "
                            f"[project] precision = {floor:g} m (a shorter edge cannot keep its shape on the snap "
                            "grid)")
    t = data["terrain"]
    if t["near_edge"] > t["max_edge"]:
        problems.append(f"[terrain] near_edge = {t['near_edge']} must not exceed max_edge = {t['max_edge']}")
    m = data["mesh"]
    if m["building_size"] > m["max_size"] or m["terrain_size"] > m["max_size"]:
        problems.append(f"[mesh] building_size and terrain_size must not exceed max_size = {m['max_size']}")
    if m["boundary_layers"] > 0 and m["engine"] == "gmsh":
        problems.append(f"[mesh] boundary_layers = {m['boundary_layers']}: prism layers are made by the netgen engine "
                        f"only, not by engine = {m['engine']!r} (use \"netgen\" or \"auto\")")
    if m["cells"] == "poly" and "openfoam" not in m["formats"] and not data["case"]["enabled"]:
        problems.append("[mesh] cells = \"poly\": the polyhedra are written only in the openfoam format and the "
                        "OpenFOAM case; add \"openfoam\" to [mesh] formats or set [case] enabled = true")
    if m["cells"] == "poly" and m["engine"] == "snappy":
        problems.append("[mesh] cells = \"poly\": the polyhedral dual is made from tetrahedra, not from "
                        "engine = \"snappy\"'s hex-dominant mesh (use engine = \"auto\", \"gmsh\" or \"netgen\")")
    _check_landcover(data, raw, problems)
    st = data["study"]
    if st["directions"] and st["sectors"]:
        problems.append(f"[study]: give directions or sectors, not both (directions = {st['directions']}, "
                        f"sectors = {st['sectors']})")
    if (st["directions"] or st["sectors"]) and not (data["domain"]["enabled"] and data["case"]["enabled"]):
        problems.append("[study]: a wind study needs [domain] enabled = true and [case] enabled = true")
    if st["climate"] and not os.path.exists(st["climate"]):
        problems.append(f"[study] climate = {raw.get('study', {}).get('climate')!r}: file not found ({st['climate']})")
    if problems:
        raise ConfigError(source, problems)
    return Config(data, source, base_dir)


def _check_landcover(data: dict, raw: dict, problems: list[str]) -> None:
    """[landcover]: the source exists when classes are given, class names distinct and not the
    default class's, canopies with base < height."""
    lc = data["landcover"]
    classes = lc["classes"] or []
    if classes and not lc["path"]:
        problems.append("[landcover] classes: give [landcover] path (the land-cover polygons)")
    elif lc["path"] and not os.path.exists(lc["path"]):
        problems.append(f"[landcover] path = {raw.get('landcover', {}).get('path')!r}: file not found ({lc['path']})")
    names = [c["name"] for c in classes]
    for nm in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"[[landcover.classes]] name = {nm!r}: given {names.count(nm)} times (one patch each)")
    if lc["default_class"] in names:
        problems.append(f"[landcover] default_class = {lc['default_class']!r}: also the name of a class in "
                        "[[landcover.classes]] (the default is what no class covers)")
    for i, c in enumerate(classes):
        cp = c.get("canopy") or {}
        if cp and cp["base"] >= cp["height"]:
            problems.append(f"[landcover.classes[{i}]] canopy: base = {cp['base']:g} must be below height = "
                            f"{cp['height']:g}")


def load(path: str) -> Config:
    """Read and validate a TOML configuration file; raises ConfigError listing every problem."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise ConfigError(path, ["file not found"]) from None
    except OSError as exc:
        raise ConfigError(path, [f"cannot read the file: {exc.strerror or exc}"]) from None
    if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark (Windows editors write one): not TOML, dropped
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError(path, [f"not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line}, column {col}; "
                                 "TOML files are UTF-8 (save it as UTF-8)"]) from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, [f"not valid TOML: {exc}"]) from None
    return from_dict(raw, source=path, base_dir=os.path.dirname(os.path.abspath(path)))
