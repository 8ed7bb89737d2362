"""The configuration: defaults, up-front validation that reports every problem at once."""
import os

import pytest
from conftest import OKC_SHP, OKC_TOML

from cityseam import config


def test_okc_sample_config_is_valid():
    cfg = config.load(OKC_TOML)
    assert cfg["footprints"]["path"] == os.path.abspath(OKC_SHP)
    assert cfg["footprints"]["height_field"] == "AVGHT_M"
    assert cfg["project"]["precision"] == 0.001
    assert cfg.name == "okc"
    # output dir resolved relative to the config file
    assert cfg["output"]["dir"] == os.path.join(os.path.dirname(OKC_TOML), "out")


def test_every_problem_is_reported_at_once(tmp_path):
    raw = {
        "project": {"precision": -1, "colour": "red"},
        "footprints": {"path": "missing.shp", "height_scale": "tall"},
        "buildings": {"engine": "magic"},
        "output": {"formats": ["step", "dwg"]},
        "nonsense": {},
    }
    with pytest.raises(config.ConfigError) as err:
        config.from_dict(raw, source="bad.toml", base_dir=str(tmp_path))
    problems = err.value.problems
    text = "\n".join(problems)
    assert "[project] precision = -1: must be > 0" in text
    assert "[project] colour: unknown key" in text
    assert "[footprints] height_scale = 'tall': must be a number" in text
    assert "[buildings] engine = 'magic': allowed values are ['walk', 'occ', 'crosscheck']" in text
    assert "unknown ['dwg']" in text
    assert "[nonsense]: unknown section" in text
    assert "file not found" in text
    assert "give height_field, floors_field or a default_height > 0" in text
    assert len(problems) == 8
    assert str(err.value).startswith("bad.toml: 8 problem(s)")


def test_no_height_source_is_an_error(tmp_path):
    shp = tmp_path / "a.shp"
    shp.write_bytes(b"")
    with pytest.raises(config.ConfigError, match="height_field, floors_field or a default_height"):
        config.from_dict({"footprints": {"path": str(shp)}}, base_dir=str(tmp_path))


def test_bad_toml_names_the_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[project\nname=1")
    with pytest.raises(config.ConfigError, match="(?s)broken.toml.*not valid TOML"):
        config.load(str(p))


def test_bbox_and_consistency_checks(tmp_path):
    raw = {"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M", "clip": [10, 0, 5, 1]},
           "terrain": {"near_edge": 80.0, "max_edge": 50.0}}
    with pytest.raises(config.ConfigError) as err:
        config.from_dict(raw, base_dir=str(tmp_path))
    text = "\n".join(err.value.problems)
    assert "xmin < xmax" in text
    assert "near_edge = 80.0 must not exceed max_edge = 50.0" in text


def test_every_key_has_a_doc_and_a_valid_default():
    for section, keys in config.SCHEMA.items():
        for name, key in keys.items():
            assert key.doc, f"{section}.{name} has no doc"
            if key.choices and key.kind == "str":
                assert key.default in key.choices, f"{section}.{name}"


def test_boundary_layers_load_and_negative_counts_are_refused(tmp_path):
    raw = {"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M"}, "mesh": {"boundary_layers": 3}}
    assert config.from_dict(raw, base_dir=str(tmp_path))["mesh"]["boundary_layers"] == 3
    raw["mesh"]["boundary_layers"] = -1
    with pytest.raises(config.ConfigError, match="boundary_layers"):
        config.from_dict(raw, base_dir=str(tmp_path))


def test_boundary_layers_need_the_netgen_engine(tmp_path):
    raw = {"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M"},
           "mesh": {"boundary_layers": 2, "engine": "gmsh"}}
    with pytest.raises(config.ConfigError, match="netgen engine only"):
        config.from_dict(raw, base_dir=str(tmp_path))
    raw["mesh"]["engine"] = "netgen"
    assert config.from_dict(raw, base_dir=str(tmp_path))["mesh"]["engine"] == "netgen"


def test_engine_auto_is_gmsh_unless_layers_are_asked_for(tmp_path):
    from cityseam.volume.mesh import resolve_engine

    raw = {"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M"}}
    m = config.from_dict(raw, base_dir=str(tmp_path))["mesh"]
    assert m["engine"] == "auto" and resolve_engine(m) == "gmsh"
    raw["mesh"] = {"boundary_layers": 3}
    m = config.from_dict(raw, base_dir=str(tmp_path))["mesh"]
    assert m["engine"] == "auto" and resolve_engine(m) == "netgen"
    assert resolve_engine(dict(m, engine="netgen", boundary_layers=0)) == "netgen"


def test_terrain_triangulator_choices(tmp_path):
    raw = {"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M"}}
    assert config.from_dict(raw, base_dir=str(tmp_path))["terrain"]["triangulator"] == "cdt"
    raw["terrain"] = {"triangulator": "triangle"}
    with pytest.raises(config.ConfigError, match="triangulator"):
        config.from_dict(raw, base_dir=str(tmp_path))


def _site(**sections):
    raw = {"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M"}}
    for name, values in sections.items():
        raw.setdefault(name, {}).update(values)
    return raw


def test_a_toml_file_that_is_not_utf8_names_the_byte_and_its_place(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes('[project]\nname = "Bâtiment"\n'.encode("latin-1"))
    with pytest.raises(config.ConfigError) as err:
        config.load(str(p))
    assert err.value.problems == ["not UTF-8 text: byte 0xe2 at line 2, column 10; TOML files are UTF-8 "
                                  "(save it as UTF-8)"]
    assert str(err.value).startswith(str(p))


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + f'[footprints]\npath = "{OKC_SHP}"\nheight_field = "AVGHT_M"\n'.encode())
    assert config.load(str(p))["footprints"]["height_field"] == "AVGHT_M"


def test_a_folder_as_the_config_is_an_error_not_a_traceback(tmp_path):
    with pytest.raises(config.ConfigError, match="cannot read the file"):
        config.load(str(tmp_path))


def test_non_finite_numbers_are_refused_everywhere_a_number_is_expected(tmp_path):
    inf, nan = float("inf"), float("nan")
    raw = _site(footprints={"clip": [-inf, -inf, inf, inf]}, terrain={"margin": inf, "max_edge": nan},
                case={"source": [0.0, nan, 10.0]})
    with pytest.raises(config.ConfigError) as err:
        config.from_dict(raw, base_dir=str(tmp_path))
    text = "\n".join(err.value.problems)
    assert "[footprints] clip = [-inf, -inf, inf, inf]: must be [] or a list of 4 finite numbers" in text
    assert "[terrain] margin = inf: must be a finite number" in text
    assert "[terrain] max_edge = nan: must be a finite number" in text
    assert "[case] source = [0.0, nan, 10.0]: must be [] or a list of 3 finite numbers" in text
    assert len(err.value.problems) == 4


@pytest.mark.parametrize("name,why", [
    ("../../x/evil", "without / or \\"), ("/tmp/evil", "without / or \\"), ("a\\b", "without / or \\"),
    (".", "not '.' or '..'"), ("..", "not '.' or '..'"), ("site\0x", "NUL"), ("tab\there", "printable"),
    ("x" * 201, "at most 200 bytes")])
def test_project_name_must_be_a_file_name_stem(tmp_path, name, why):
    """FAULTS 5: "../../x/evil" or an absolute path wrote files outside --out; a NUL passed check."""
    with pytest.raises(config.ConfigError) as err:
        config.from_dict(_site(project={"name": name}), base_dir=str(tmp_path))
    assert len(err.value.problems) == 1
    assert err.value.problems[0].startswith(f"[project] name = {name!r}: must") and why in err.value.problems[0]


def test_a_non_ascii_site_name_is_kept_as_it_is(tmp_path):
    """FAULTS 25: "ü config" became "?_config_*"."""
    assert config.from_dict(_site(project={"name": "Zürich Nord"}), base_dir=str(tmp_path)).name == "Zürich Nord"
    p = tmp_path / "ü config.toml"
    p.write_text(f'[footprints]\npath = "{OKC_SHP}"\nheight_field = "AVGHT_M"\n', encoding="utf-8")
    assert config.load(str(p)).name == "ü config"


def test_a_nul_in_any_string_or_path_is_refused(tmp_path):
    raw = _site(footprints={"path": OKC_SHP + "\0x", "layer": "a\0"})
    with pytest.raises(config.ConfigError) as err:
        config.from_dict(raw, base_dir=str(tmp_path))
    text = "\n".join(err.value.problems)
    assert "[footprints] layer = 'a\\x00': must not contain a NUL character" in text
    assert "[footprints] path = " in text and text.count("must not contain a NUL character") == 2


def test_sizes_below_ten_snap_cells_are_refused_with_the_bound(tmp_path):
    """FAULTS 18: near_edge = 1e-9 asked for a 1.16 TiB allocation."""
    raw = _site(terrain={"near_edge": 1e-9}, mesh={"building_size": 0.005})
    with pytest.raises(config.ConfigError) as err:
        config.from_dict(raw, base_dir=str(tmp_path))
    text = "\n".join(err.value.problems)
    assert "[terrain] near_edge = 1e-09: must be at least 10 x [project] precision = 0.01 m" in text
    assert "[mesh] building_size = 0.005: must be at least 10 x [project] precision = 0.01 m" in text
    raw["project"] = {"precision": 1e-5}  # a finer snap grid allows them ...
    raw["terrain"] = {"near_edge": 1e-4}
    assert config.from_dict(raw, base_dir=str(tmp_path))["terrain"]["near_edge"] == 1e-4
    raw["project"] = {"precision": 1e-9}  # ... down to a micrometre
    with pytest.raises(config.ConfigError, match=r"\[project\] precision = 1e-09: must be >= 1e-6"):
        config.from_dict(raw, base_dir=str(tmp_path))


def test_flat_elevation_must_be_plausible_on_earth(tmp_path):
    """FAULTS 10: flat_elevation = 1e12 flattened the buildings in the 9-digit ASCII STL."""
    with pytest.raises(config.ConfigError, match=r"flat_elevation = 1000000000000.0: must be a plausible elevation"):
        config.from_dict(_site(terrain={"flat_elevation": 1e12}), base_dir=str(tmp_path))
    assert config.from_dict(_site(terrain={"flat_elevation": -420.0}), base_dir=str(tmp_path))["terrain"][
        "flat_elevation"] == -420.0


def test_the_building_files_keep_a_non_ascii_site_name(tmp_path):
    """The file names use the name as given ("?_config_*" before); inside the files it stays ASCII."""
    import numpy as np

    from cityseam.core.model import Building, Footprint, Frame
    from cityseam.export.buildings import write_buildings
    from cityseam.union.solids import polyhedron_area, prism, prism_volume

    f = Footprint(fid="a", building_id="a", shell=np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]),
                  holes=[], base=0.0, top=5.0)
    p = prism(f)
    b = Building(bid="a", members=["a"], polyhedra=[p], volume=prism_volume(f), area=polyhedron_area(p), engine="walk")
    frame = Frame(crs_wkt="", crs_name="NAD83 / UTM zone 14N", origin=(0.0, 0.0), epsg=26914)
    paths = write_buildings([b], str(tmp_path), ["stl", "obj"], frame, "ü config")
    assert sorted(os.path.basename(q) for q in paths) == [
        "ü config_buildings.frame.json", "ü config_buildings.obj", "ü config_buildings.stl"]
    assert sorted(os.listdir(tmp_path)) == sorted(os.path.basename(q) for q in paths)
    (tmp_path / "ü config_buildings.stl").read_text(encoding="ascii")  # ASCII inside
