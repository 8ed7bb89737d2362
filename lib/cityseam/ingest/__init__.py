"""Reading the inputs: vector sources of footprints through OGR (:mod:`.vector`) and the terrain's
DEM rasters through GDAL (:mod:`.dem`)."""
from .dem import FlatGround, Ground, load_ground
from .vector import ReadResult, read_features


def _keep_gdal_exception_modes() -> None:
    """Set each GDAL binding's exception mode explicitly, to the mode it is in now.

    GDAL 3.9+ (Debian 13 has 3.10) emits a FutureWarning at the first call into gdal, ogr or osr whose
    mode was never set explicitly (GDAL 4 will raise by default). Setting the current mode keeps the
    behaviour of every GDAL version (the code checks return values where it runs without exceptions)
    and silences the warning. No-op without GDAL: the workbench then names python3-gdal as missing.
    """
    try:
        from osgeo import gdal, ogr, osr
    except ImportError:
        return
    for mod in (gdal, ogr, osr):
        if hasattr(mod, "GetUseExceptions") and not mod.GetUseExceptions():
            mod.DontUseExceptions()


_keep_gdal_exception_modes()

__all__ = ["FlatGround", "Ground", "ReadResult", "load_ground", "read_features"]
