"""Shared test fixtures: data paths, FreeCAD on sys.path, an output folder per test."""
import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIB = os.path.join(ROOT, "lib")
if LIB not in sys.path:
    sys.path.insert(0, LIB)

DATA = os.path.join(ROOT, "tests", "data")      # small fixtures and real data copied for tests
SAMPLES = os.path.join(ROOT, "samples")
OKC_SHP = os.path.join(SAMPLES, "okc", "OKCSmallDomainJU2003.shp")
OKC_TOML = os.path.join(SAMPLES, "okc", "okc.toml")


@pytest.fixture
def outdir(tmp_path):
    """A fresh output folder."""
    d = tmp_path / "out"
    d.mkdir()
    return str(d)


@pytest.fixture(scope="session")
def Part():
    """FreeCAD's Part module (OpenCASCADE)."""
    from cityseam.core.occ import part
    return part()
