"""The CFD domain: sizing by the urban-CFD guidelines (:mod:`.sizing`), the flat edge ring the ground
eases into (:mod:`.ground`), and closing the city surface with sides and a top (:mod:`.close`).

Stage: footprints -> union -> **domain** -> surface -> close (**domain**) -> volume -> export.
"""
from .close import close_domain, patch_areas, verify_closed
from .ground import EasedGround, ease_ground
from .sizing import (
                     GUIDELINES,
                     PATCH_TYPES,
                     ROUND_SIDES,
                     WALL_PATCHES,
                     DomainSpec,
                     patch_type,
                     size_domain,
                     wind_vectors,
)

__all__ = ["GUIDELINES", "PATCH_TYPES", "ROUND_SIDES", "WALL_PATCHES", "DomainSpec", "EasedGround", "close_domain",
           "ease_ground", "patch_areas", "patch_type", "size_domain", "verify_closed", "wind_vectors"]
