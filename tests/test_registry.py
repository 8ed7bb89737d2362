"""The one Registry behind engines and formats, and the registries built on it."""
import subprocess
import sys

import pytest

from cityseam.core.model import CitySeamError
from cityseam.core.registry import Registry, RegistryError, module_check


def _two() -> Registry:
    reg = Registry("test engine")
    reg.register("b", int)
    reg.register("a", float, available=lambda: "the a library is not installed", speed="slow")
    return reg


def test_names_are_in_registration_order_and_include_unavailable_entries():
    assert _two().names() == ("b", "a")
    assert list(_two()) == ["b", "a"] and len(_two()) == 2 and "a" in _two() and "c" not in _two()


def test_lookup_of_an_unknown_name_names_the_registry_the_name_and_the_allowed_names():
    with pytest.raises(RegistryError) as err:
        _two().lookup("c")
    assert str(err.value) == "unknown test engine 'c'; allowed: ['a', 'b']"
    assert isinstance(err.value, CitySeamError) and isinstance(err.value, KeyError)


def test_lookup_of_an_unhashable_name_is_an_unknown_name_not_a_type_error():
    with pytest.raises(RegistryError, match="unknown test engine"):
        _two().lookup(["a"])


def test_lookup_of_an_unavailable_entry_says_why():
    with pytest.raises(RegistryError) as err:
        _two().lookup("a")
    assert str(err.value) == "test engine 'a' is unavailable: the a library is not installed"


def test_available_maps_each_name_to_none_or_its_reason_and_a_raising_check_is_a_reason():
    reg = _two()
    reg.register("c", str, available=lambda: 1 / 0)
    assert reg.available() == {"b": None, "a": "the a library is not installed",
                               "c": "ZeroDivisionError: division by zero"}
    with pytest.raises(RegistryError, match="'c' is unavailable: ZeroDivisionError"):
        reg.lookup("c")


def test_registering_a_taken_name_is_an_error_unless_replace_is_given():
    reg = _two()
    with pytest.raises(RegistryError, match=r"'b' is already registered \(builtins:int\); pass replace=True"):
        reg.register("b", str)
    assert reg.lookup("b") is int
    reg.register("b", str, replace=True)
    assert reg.lookup("b") is str and reg.names() == ("b", "a")


def test_names_must_be_non_empty_strings():
    with pytest.raises(RegistryError, match="non-empty strings"):
        Registry("x").register("", int)


def test_meta_is_kept_per_name_and_unknown_names_raise():
    reg = _two()
    assert reg.meta("a") == {"speed": "slow"} and reg.meta("b") == {}
    with pytest.raises(RegistryError, match="unknown test engine 'z'"):
        reg.meta("z")


def test_a_string_reference_is_imported_on_first_lookup_only():
    reg = Registry("test format")
    reg.register("join", "os.path:join")
    reg.register("nested", "os:path.join")
    import os.path

    assert reg.lookup("join") is os.path.join and reg.lookup("nested") is os.path.join


def test_a_bad_reference_fails_at_lookup_naming_the_entry():
    reg = Registry("test format")
    reg.register("nomod", "cityseam.no_such_module:f")
    reg.register("noattr", "os.path:no_such_function")
    reg.register("noform", "os.path.join")
    with pytest.raises(RegistryError, match=r"test format 'nomod': cannot import cityseam.no_such_module"):
        reg.lookup("nomod")
    with pytest.raises(RegistryError, match=r"'noattr': os.path has no attribute 'no_such_function'"):
        reg.lookup("noattr")
    with pytest.raises(RegistryError, match=r"'noform': the reference 'os.path.join' is not of the form"):
        reg.lookup("noform")


def test_replaced_swaps_an_entry_inside_the_block_and_restores_it_after():
    reg = _two()
    with reg.replaced("a", str):
        assert reg.lookup("a") is str
    with pytest.raises(RegistryError, match="unavailable"):
        reg.lookup("a")
    with reg.replaced("new", bytes):
        assert reg.names() == ("b", "a", "new")
    assert reg.names() == ("b", "a")


def test_module_check_finds_a_module_without_importing_it():
    assert module_check("json")() is None
    reason = module_check("cityseam_no_such_module", "pip install it")()
    assert reason == ("the cityseam_no_such_module module cannot be imported (not found on sys.path); "
                      "pip install it")
    with pytest.raises(ValueError, match="top-level"):
        module_check("netgen.meshing")


def test_the_mesh_engine_checks_never_import_netgen_or_gmsh():
    code = ("import sys; from cityseam.volume.mesh import MESH_ENGINES; MESH_ENGINES.available(); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('netgen', 'gmsh', 'pyngcore')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_registry_knows_its_built_in_names_in_the_configs_order():
    from cityseam.export.buildings import BUILDING_FORMATS
    from cityseam.export.mesh import MESH_FORMATS
    from cityseam.export.surface import SURFACE_FORMATS
    from cityseam.union import UNION_ENGINES
    from cityseam.volume.mesh import MESH_ENGINES

    assert UNION_ENGINES.names() == ("walk", "occ", "crosscheck")
    assert BUILDING_FORMATS.names() == ("step", "stl", "stl_binary", "obj", "brep")
    assert SURFACE_FORMATS.names() == ("stl", "stl_binary", "obj", "vtu", "step")
    assert MESH_FORMATS.names() == ("openfoam", "fluent", "gmsh", "vtu", "stl", "step", "vol")
    assert MESH_ENGINES.names() == ("gmsh", "netgen", "snappy")


def test_every_built_in_entry_resolves_to_a_callable():
    from cityseam.export.buildings import BUILDING_FORMATS
    from cityseam.export.mesh import MESH_FORMATS
    from cityseam.export.surface import SURFACE_FORMATS
    from cityseam.union import UNION_ENGINES
    from cityseam.volume.mesh import MESH_ENGINES

    for reg in (UNION_ENGINES, BUILDING_FORMATS, SURFACE_FORMATS, MESH_FORMATS, MESH_ENGINES):
        for name, reason in reg.available().items():
            if reason is None:
                assert callable(reg.lookup(name)), f"{reg.kind} {name}"
    assert UNION_ENGINES.lookup("walk")().name == "walk"


def test_the_config_reads_its_engine_and_format_names_from_the_registries():
    from cityseam import config
    from cityseam.export.buildings import BUILDING_FORMATS
    from cityseam.export.mesh import MESH_FORMATS
    from cityseam.union import UNION_ENGINES
    from cityseam.volume.mesh import MESH_ENGINES

    s = config.SCHEMA
    assert list(s["buildings"]["engine"].choices) == list(UNION_ENGINES.names())
    assert list(s["output"]["formats"].choices) == list(BUILDING_FORMATS.names())
    assert list(s["mesh"]["formats"].choices) == list(MESH_FORMATS.names())
    assert list(s["mesh"]["engine"].choices) == ["auto", *MESH_ENGINES.names()]
    for section, key in (("mesh", "formats"), ("output", "formats")):
        default = s[section][key].default
        assert default and set(default) <= set(s[section][key].choices), f"[{section}] {key}"
    with UNION_ENGINES.replaced("mine", "cityseam.union.walk:WalkEngine"):
        assert "mine" in s["buildings"]["engine"].choices


def test_importing_the_config_imports_no_engine_or_writer_module():
    code = ("import sys, cityseam.config; "
            "print(sorted(m for m in sys.modules if m.startswith(('cityseam.union', 'cityseam.export', "
            "'cityseam.volume'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
