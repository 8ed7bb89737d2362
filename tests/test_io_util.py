"""Atomic output: whole files or none, with ordinary permissions."""
import os
import stat

import pytest

from cityseam.core.io_util import MANIFEST, atomic_dir, atomic_open


def test_file_appears_whole_with_umask_permissions(tmp_path):
    p = tmp_path / "a.txt"
    with atomic_open(str(p)) as fh:
        fh.write("hello")
        assert not p.exists()  # not visible until the block succeeds
    assert p.read_text() == "hello"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask


def test_failed_write_leaves_nothing(tmp_path):
    p = tmp_path / "b.txt"
    with pytest.raises(RuntimeError):
        with atomic_open(str(p)) as fh:
            fh.write("half")
            raise RuntimeError("crash")
    assert os.listdir(tmp_path) == []


def test_dir_replaced_as_a_whole(tmp_path):
    d = tmp_path / "case"
    with atomic_dir(str(d)) as tmp:
        open(os.path.join(tmp, "old"), "w").write("x")
    with atomic_dir(str(d)) as tmp:
        open(os.path.join(tmp, "new"), "w").write("y")
    assert sorted(os.listdir(d)) == [MANIFEST, "new"]  # CitySeam wrote all of the old one: replaced
    with pytest.raises(RuntimeError):
        with atomic_dir(str(d)) as tmp:
            open(os.path.join(tmp, "newer"), "w").write("z")
            raise RuntimeError("crash")
    assert sorted(os.listdir(d)) == [MANIFEST, "new"]
    assert sorted(os.listdir(tmp_path)) == ["case"]


def test_a_folder_cityseam_did_not_write_is_moved_aside_not_replaced(tmp_path):
    d = tmp_path / "case"
    d.mkdir()
    (d / "old").write_text("x")
    with atomic_dir(str(d)) as tmp:
        open(os.path.join(tmp, "new"), "w").write("y")
    assert sorted(os.listdir(d)) == [MANIFEST, "new"]
    aside = [n for n in os.listdir(tmp_path) if n != "case"]
    assert len(aside) == 1 and aside[0].startswith("case.previous-")
    assert (tmp_path / aside[0] / "old").read_text() == "x"
