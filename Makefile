# CitySeam: `make demo` and `make test` install whatever is missing first (make setup).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
# Supported systems: Debian 12 (bookworm: FreeCAD 0.20, Python 3.11) and Debian 13 (trixie: FreeCAD 1.0,
# Python 3.13). The release is read from /etc/os-release; `make setup CODENAME=trixie` overrides it.
CODENAME ?= $(shell . /etc/os-release 2>/dev/null && echo $$VERSION_CODENAME)
APT_PACKAGES_COMMON := freecad-python3 freecad python3-gdal gdal-bin python3-pyshp python3-venv python3-pip \
	xvfb xauth openfoam gmsh g++
APT_PACKAGES_bookworm := $(APT_PACKAGES_COMMON)
# Python 3.13's venv has no setuptools of its own: `pip install -e .` (no build isolation) uses Debian's
APT_PACKAGES_trixie := $(APT_PACKAGES_COMMON) python3-setuptools
APT_PACKAGES := $(or $(APT_PACKAGES_$(CODENAME)),$(APT_PACKAGES_bookworm))
STAMP := $(VENV)/.cityseam-setup
FREECAD_MOD := $(HOME)/.local/share/FreeCAD/Mod
# the compiled 2D mesher (cityseam.native); without it cityseam.mesh2d.tri2d meshes in numpy, slower
NATIVE := lib/cityseam/native/libcsmesh.so
NATIVE_SRC := lib/cityseam/native/csmesh.cpp lib/cityseam/native/cscheck.cpp lib/cityseam/native/csraster.cpp $(wildcard lib/cityseam/native/cdt/*.h lib/cityseam/native/cdt/*.hpp)

.PHONY: setup apt apt-list native link demo test test-fast test-debian13 bench clean

setup: apt $(STAMP) native link

native: $(NATIVE)

$(NATIVE): $(NATIVE_SRC)
	g++ -O3 -ffp-contract=off -std=c++17 -fPIC -shared -pthread -o $@.tmp $(filter %.cpp,$^) && mv $@.tmp $@

apt:
	@case "$(CODENAME)" in bookworm|trixie) ;; *) echo "Note: $(CODENAME) is not Debian 12 (bookworm) or 13 (trixie);" \
	  "installing the Debian 12 package names"; esac
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "Installing Debian packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q --no-install-recommends $$missing; \
	fi

$(STAMP): requirements.txt requirements-test.txt pyproject.toml
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install -q --upgrade "pip==24.3.1"
	$(PY) -m pip install -q -r requirements-test.txt
	$(PY) -m pip install -q --no-build-isolation --no-deps -e .
	@touch $(STAMP)

# the Debian packages `make apt` installs on $(CODENAME), one line (ci/debian13 caches them in its system)
apt-list:
	@echo $(APT_PACKAGES)

link:
	@mkdir -p $(FREECAD_MOD)
	@if [ -L $(FREECAD_MOD)/CitySeam ] || [ ! -e $(FREECAD_MOD)/CitySeam ]; then \
	  if [ "$$(readlink $(FREECAD_MOD)/CitySeam)" != "$(CURDIR)" ]; then \
	    ln -sfn $(CURDIR) $(FREECAD_MOD)/CitySeam; \
	    echo "Linked the workbench: $(FREECAD_MOD)/CitySeam -> $(CURDIR)"; fi; \
	else echo "Note: $(FREECAD_MOD)/CitySeam is a folder, not a link: left alone"; fi

demo: setup
	$(VENV)/bin/cityseam run samples/okc/okc.toml --out out/okc

test: setup
	$(PY) -m pytest -q --durations=25 tests

test-fast: setup
	$(PY) -m pytest -q -m "not slow" tests

# the FreeCAD-facing tests and the OKC demo on Debian 13 (FreeCAD 1.0), in a cached debootstrap'd system
test-debian13:
	ci/debian13 run

bench: setup
	$(PY) bench/run_all.py

clean:
	rm -rf out .pytest_cache
