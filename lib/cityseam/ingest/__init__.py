"""Reading the inputs: vector sources of footprints through OGR (:mod:`.vector`) and the terrain's
DEM rasters through GDAL (:mod:`.dem`)."""
from .dem import FlatGround, Ground, load_ground
from .vector import ReadResult, read_features

__all__ = ["FlatGround", "Ground", "ReadResult", "load_ground", "read_features"]
