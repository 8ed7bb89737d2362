"""The one Registry behind engines and formats, and the registries built on it."""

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
