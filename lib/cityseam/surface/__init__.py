"""The seamless surface stage: terrain + buildings -> one watertight, oriented surface.

Steps (see :mod:`cityseam.surface.build`): :mod:`.placing`, :mod:`.curves`, :mod:`.sizing`,
:mod:`.meshing`, :mod:`.assembling`, :mod:`.checks`; :mod:`.quality` rates and draws the result.
"""
from cityseam.surface.build import build_surface
from cityseam.surface.checks import boundary_loops, broken_edges, check_surface, self_intersections, terrain_fit
from cityseam.surface.placing import collapse_short_edges, ground_reference, ground_references, patch_word

__all__ = ["boundary_loops", "broken_edges", "build_surface", "check_surface", "collapse_short_edges",
           "ground_reference", "ground_references", "patch_word", "self_intersections", "terrain_fit"]
