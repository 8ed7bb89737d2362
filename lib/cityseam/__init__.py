"""CitySeam: seamless, watertight terrain-and-building surfaces and CFD volume meshes from GIS data.

The pipeline (see :mod:`cityseam.pipeline`): read -> footprints -> union -> terrain -> stitch
-> domain -> volume mesh -> export and report. The library has no GUI imports.
"""
__version__ = "0.1.0"

from cityseam.core.model import Cancelled, CancelToken, CitySeamError  # noqa: F401
