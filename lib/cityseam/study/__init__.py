"""Wind studies: a case per wind direction from one mesh (:mod:`.cases`), running them in parallel
(:mod:`.solve`), the wind climate (:mod:`.climate`) and the pedestrian wind-comfort maps (:mod:`.comfort`).
"""
from .cases import case_dirs, case_name, load_study, side_inflow, study_directions, write_study

__all__ = ["case_dirs", "case_name", "load_study", "side_inflow", "study_directions", "write_study"]
