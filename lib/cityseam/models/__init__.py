"""3D city models as buildings: check, repair and account for every solid, then unite them.

The stage that takes the footprints stage's place for ``[buildings] source = "model"``: its own
folder because its input (solids of any shape, with semantics) and its checks (val3dity's) are not
those of 2D footprints; it hands the same things on (a FootprintSet-like accounting, Building
objects with polyhedra) so the surface, volume and export stages run unchanged.
"""
from .build import FELL_BACK, GROUND_SNAP, ModelSet, load_model, unite_model
from .repair import CODES, check_part

__all__ = ["FELL_BACK", "GROUND_SNAP", "ModelSet", "load_model", "unite_model", "CODES", "check_part"]
