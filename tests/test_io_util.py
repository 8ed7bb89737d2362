"""Atomic output: whole files or none, with ordinary permissions."""
import os
import stat

import pytest

from cityseam.core.io_util import atomic_dir, atomic_open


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
    d.mkdir()
    (d / "old").write_text("x")
    with atomic_dir(str(d)) as tmp:
        open(os.path.join(tmp, "new"), "w").write("y")
    assert sorted(os.listdir(d)) == ["new"]
    with pytest.raises(RuntimeError):
        with atomic_dir(str(d)) as tmp:
            open(os.path.join(tmp, "newer"), "w").write("z")
            raise RuntimeError("crash")
    assert sorted(os.listdir(d)) == ["new"]
    assert sorted(os.listdir(tmp_path)) == ["case"]
