"""Defaults that finish on a user's first try."""
from conftest import OKC_SHP

from cityseam import config


def test_the_default_mesh_formats_are_openfoam_and_vtu_and_step_is_on_request():
    cfg = config.from_dict({"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M"}}, source="t", base_dir=".")
    assert cfg["mesh"]["formats"] == ["openfoam", "vtu"]
    assert "step" in config.SCHEMA["mesh"]["formats"].choices  # still available when asked for
