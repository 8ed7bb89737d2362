"""Misuse of a run caught before any work, or turned into a clear error: a site name whose files would
overwrite the surface's, a [case] source outside the domain, an empty --out, a full or read-only disk."""
import errno
import json
import os
import textwrap

import pytest

from conftest import OKC_SHP

from cityseam import config, pipeline
from cityseam.core.model import CitySeamError


def _cfg(tmp_path, name="tiny", stem="tiny", extra=""):
    p = tmp_path / f"{stem}.toml"
    p.write_text(textwrap.dedent(f"""
        [project]
        name = "{name}"
        [footprints]
        path = "{OKC_SHP}"
        height_field = "AVGHT_M"
        clip = [634200, 3925700, 634400, 3925900]
        [terrain]
        near_edge = 8.0
        max_edge = 40.0
        [domain]
        enabled = false
        [output]
        formats = ["stl"]
    """) + extra)
    return config.load(str(p))


def test_a_config_named_surface_toml_is_refused_before_anything_is_written(tmp_path):
    cfg = _cfg(tmp_path, name="", stem="surface")
    out = tmp_path / "out"
    with pytest.raises(CitySeamError) as err:
        pipeline.run(cfg, str(out))
    assert "surface.toml" in str(err.value) and "[project] name" in str(err.value)
    assert not out.exists()


def test_an_explicit_reserved_name_is_refused_too(tmp_path):
    with pytest.raises(CitySeamError, match=r"\[project\] name gives the site name 'report'"):
        pipeline.run(_cfg(tmp_path, name="report"), str(tmp_path / "out"))


def test_an_empty_out_is_an_error_not_the_default_folder(tmp_path):
    with pytest.raises(CitySeamError, match="--out: an empty path"):
        pipeline.run(_cfg(tmp_path), "")


def test_a_case_source_outside_the_domain_is_refused_before_meshing(tmp_path, monkeypatch):
    extra = textwrap.dedent("""
        [case]
        source = [0.0, 0.0, 2.0]
    """)
    cfg = _cfg(tmp_path, extra=extra)
    cfg.data["domain"]["enabled"] = True
    called = []
    monkeypatch.setattr(pipeline, "stage_surface", lambda *a, **k: called.append(1) or (_ for _ in ()).throw(
        AssertionError("meshing started")))
    with pytest.raises(CitySeamError, match=r"\[case\] source = \[0.0, 0.0, 2.0\]: outside the CFD domain"):
        pipeline.run(cfg, str(tmp_path / "out"))
    assert called == []
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["status"] == "failed" and "outside the CFD domain" in rep["error"]


def test_a_full_disk_is_a_clear_error_and_the_report_still_says_failed(tmp_path, monkeypatch):
    from cityseam.export import buildings

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", "tiny_buildings.stl")
    monkeypatch.setattr(buildings, "write_buildings", full)
    out = tmp_path / "out"
    with pytest.raises(CitySeamError) as err:
        pipeline.run(_cfg(tmp_path), str(out))
    assert "cannot write the outputs: No space left on device (tiny_buildings.stl)" in str(err.value)
    assert json.loads((out / "report.json").read_text())["status"] == "failed"


def test_an_out_that_cannot_be_created_is_a_clear_error(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    for out in ("/proc/cityseam-test-out", str(blocker / "sub"), os.devnull):
        with pytest.raises(CitySeamError, match="--out"):
            pipeline.run(_cfg(tmp_path), out)


def test_surface_step_is_written_on_request_with_the_named_buildings(tmp_path):
    cfg = _cfg(tmp_path)
    cfg.data["output"]["surface_formats"] = ["stl", "step"]
    res = pipeline.run(cfg, str(tmp_path / "out"))
    step = tmp_path / "out" / "surface.step"
    assert str(step) in res.outputs and not (tmp_path / "out" / "surface.obj").exists()
    text = step.read_text(errors="replace")
    assert text.startswith("ISO-10303-21;") and "'terrain'" in text
    ids = [b.bid for b in res.site.buildings]
    assert ids and all(f"'{bid}'" in text for bid in ids)


def test_an_unknown_surface_format_is_a_config_error(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(f'[footprints]\npath = "{OKC_SHP}"\nheight_field = "AVGHT_M"\n[output]\nsurface_formats = ["dxf"]\n')
    with pytest.raises(CitySeamError, match=r"surface_formats.*dxf"):
        config.load(str(p))
