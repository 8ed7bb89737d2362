"""Shared machinery of the CitySeam document objects (App level, no GUI imports).

Every stage object is an App::FeaturePython-style proxy whose ``execute()`` calls exactly one
library stage (``cityseam.pipeline.stage_*``). Its properties are generated from
``cityseam.config.SCHEMA`` (one property per key of the config sections the object owns, the
key's doc string as tooltip), so the document *is* the configuration: the config a stage sees
is assembled from the properties of the object and of everything upstream of it.

Results and restore. The geometry a user sees (Part solids, meshes, the Fem mesh) lives in the
objects' own Shape / Mesh / FemMesh properties and is saved in the .FCStd. The library's plain
data (FootprintSet, Buildings, Surface, VolumeMesh) is cached in memory by each proxy, keyed by a
signature of every input (property values upstream, input file times). After a document is
reopened the caches are empty; a stage that needs an upstream result recomputes it on demand
(the stages are deterministic), so nothing big is stored twice and nothing stale is ever used.

Long stages: :func:`plan` (GUI thread) lists the stages whose cached result is missing or stale;
:func:`run_steps` runs them and may be called from a worker thread (it touches no document);
afterwards ``doc.recompute()`` finds the fresh cache and only applies the result.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from typing import Any, Optional

import FreeCAD

from cityseam import config as cs_config
from cityseam.core.model import CitySeamError

# config key kind -> FreeCAD property type
_KIND_TYPES = {
    "str": "App::PropertyString",
    "path": "App::PropertyFile",
    "float": "App::PropertyFloat",
    "int": "App::PropertyInteger",
    "bool": "App::PropertyBool",
    "list[str]": "App::PropertyStringList",
    "list[float]": "App::PropertyFloatList",
    "bbox": "App::PropertyFloatList",
    "point": "App::PropertyFloatList",
    "float?": "App::PropertyString",
}
# config keys whose CamelCase name would clash with FreeCAD's own attributes
_RENAMES = {("project", "name"): "SiteName", ("output", "dir"): "OutputDir",
            ("output", "formats"): "BuildingFormats", ("mesh", "formats"): "MeshFormats",
            ("case", "source"): "TracerSource"}
_DIR_KEYS = {("output", "dir")}

STATUS_GROUP = "Result"

# The library works in metres; FreeCAD's unit of length is the millimetre. Shapes, meshes and the
# Fem mesh are shown scaled by this factor so that FreeCAD's measurements, Part tools and its own
# exporters see real sizes (a 100 m tower is 100 m in the property view, not 0.1 m).
MODEL_SCALE = 1000.0


def to_model(shape):
    """A copy of a Part shape in metres, scaled to FreeCAD's millimetres."""
    out = shape.copy()
    out.scale(MODEL_SCALE)
    return out


# names FreeCAD objects already use, or that the stage objects use for results
_RESERVED = {"Shape", "Mesh", "FemMesh", "Placement", "Label", "Label2", "Visibility", "Proxy", "Name",
             "ExpressionEngine", "Status", "Report", "Group", "Outputs", "Volume", "Count", "Area"}


def prop_name(section: str, key: str) -> str:
    """The property name of config key [section] key (height_field -> HeightField; [domain] shape ->
    DomainShape where the plain name is taken by FreeCAD or a result)."""
    if (section, key) in _RENAMES:
        return _RENAMES[(section, key)]
    name = "".join(p[:1].upper() + p[1:] for p in key.split("_"))
    return section.capitalize() + name if name in _RESERVED else name


def prop_type(section: str, key: str, spec) -> str:
    if (section, key) in _DIR_KEYS:
        return "App::PropertyPath"
    if spec.kind == "str" and spec.choices:
        return "App::PropertyEnumeration"
    return _KIND_TYPES[spec.kind]


def declare(obj, ptype: str, name: str, group: str, doc: str, default: Any = None,
            read_only: bool = False, hidden: bool = False) -> bool:
    """Add one property unless it exists (idempotent: safe on restore). Returns True if added."""
    added = False
    if name not in obj.PropertiesList:
        obj.addProperty(ptype, name, group, doc)
        added = True
        if default is not None:
            setattr(obj, name, default)
    mode = 2 if hidden else (1 if read_only else 0)
    obj.setEditorMode(name, mode)
    return added


def set_key(obj, section: str, key: str, value) -> None:
    """Set the property of [section] key from a config value."""
    spec = cs_config.SCHEMA[section][key]
    name = prop_name(section, key)
    if spec.kind == "str" and spec.choices:
        setattr(obj, name, str(value))
    elif spec.kind in ("bbox", "point", "list[float]"):
        setattr(obj, name, [float(v) for v in (value or [])])
    elif spec.kind == "list[str]":
        setattr(obj, name, [str(v) for v in (value or [])])
    elif spec.kind == "float?":
        setattr(obj, name, "" if value is None else str(value))
    elif value is not None:
        setattr(obj, name, value)


def get_key(obj, section: str, key: str):
    """The config value of [section] key from the object's property."""
    spec = cs_config.SCHEMA[section][key]
    value = getattr(obj, prop_name(section, key))
    if spec.kind in ("bbox", "point", "list[str]", "list[float]"):
        return list(value)
    if spec.kind == "float?":
        return float(value) if str(value).strip() else None
    if spec.kind == "int":
        return int(value)
    if spec.kind == "float":
        return float(value)
    if spec.kind == "bool":
        return bool(value)
    return str(value)


def config_key_of(section_keys, name: str):
    """(section, key) of a property name among the given sections, or None."""
    for section in section_keys:
        for key in cs_config.SCHEMA[section]:
            if prop_name(section, key) == name:
                return section, key
    return None


def _file_stamp(raw: dict) -> list:
    """Modification times of the input files named in a raw config (they are inputs too)."""
    stamps = []
    for section, keys in cs_config.SCHEMA.items():
        for key, spec in keys.items():
            if spec.kind == "path" and (section, key) not in _DIR_KEYS:
                path = raw.get(section, {}).get(key)
                if path and os.path.exists(path):
                    stamps.append([section, key, os.path.getmtime(path)])
    return stamps


def console_progress(label: str):
    """A progress callback writing to FreeCAD's report view / the freecadcmd log."""
    last = [-1.0]

    def progress(message: str, fraction: float) -> None:
        if fraction >= 1.0 or fraction - last[0] >= 0.25 or fraction < last[0]:
            last[0] = fraction
            FreeCAD.Console.PrintLog(f"CitySeam {label}: {message} ({100 * fraction:.0f} %)\n")
    return progress


class StageProxy:
    """Base proxy: config-driven properties, upstream links, cached stage result."""

    Type = "CitySeam::Stage"
    NOUN = "stage"
    HAS_STAGE = True  # False for the site: it only holds settings
    RESTORABLE = False  # True: restore() rebuilds the result exactly from the saved geometry
    READS: Optional[tuple] = ()  # config sections the stage reads (None: all of them)
    restored = False  # set on the instance when its result was read back from the document
    SECTIONS: tuple = ()  # config sections owned by this object
    LINKS: tuple = ()  # (property, tooltip, required)
    OUTPUTS: tuple = ()  # (type, property, tooltip) read-only results

    def __init__(self, obj, seed: Optional[dict] = None):
        obj.Proxy = self
        self._cache = None
        self.declare_properties(obj, seed or {})

    # -- properties ---------------------------------------------------------------------
    def declare_properties(self, obj, seed: Optional[dict] = None) -> None:
        """Declare every property (idempotent). ``seed``: {section: {key: value}} for new ones."""
        seed = seed or {}
        for section in self.SECTIONS:
            for key, spec in cs_config.SCHEMA[section].items():
                ptype = prop_type(section, key, spec)
                name = prop_name(section, key)
                if declare(obj, ptype, name, section.capitalize(), f"[{section}] {key}: {spec.doc}"):
                    if ptype == "App::PropertyEnumeration":
                        setattr(obj, name, list(spec.choices))
                    value = seed.get(section, {}).get(key, spec.default)
                    set_key(obj, section, key, value)
        for name, doc, _required in self.LINKS:
            declare(obj, "App::PropertyLink", name, "Inputs", doc)
        for ptype, name, doc in self.OUTPUTS:
            declare(obj, ptype, name, STATUS_GROUP, doc, read_only=True)
        declare(obj, "App::PropertyString", "Status", STATUS_GROUP,
                "outcome of the last recompute (ok, or the error message)", read_only=True)
        declare(obj, "App::PropertyString", "Report", STATUS_GROUP,
                "the stage's report (JSON), shown by CitySeam > Quality report", hidden=True)
        declare(obj, "App::PropertyFloat", "ElapsedSeconds", STATUS_GROUP,
                "wall time of the last stage run (s)", read_only=True)
        declare(obj, "App::PropertyString", "Signature", STATUS_GROUP,
                "hash of the inputs the shown result was made from", hidden=True)

    def onDocumentRestored(self, obj):
        self._cache = None
        self.declare_properties(obj)  # older files gain the properties added since

    def onChanged(self, obj, prop):
        pass

    # FreeCAD serialises the proxy; nothing of it needs saving (0.20: __getstate__, 0.21+: dumps)
    def __getstate__(self):
        return None

    def __setstate__(self, state):
        self._cache = None

    def dumps(self):
        return None

    def loads(self, state):
        self._cache = None

    # -- configuration ------------------------------------------------------------------
    def own_sections(self, obj) -> dict:
        return {s: {k: get_key(obj, s, k) for k in cs_config.SCHEMA[s]} for s in self.SECTIONS}

    def upstream(self, obj) -> list:
        """Linked input objects (None where a link is empty)."""
        return [getattr(obj, name, None) for name, _doc, _req in self.LINKS]

    def missing_links(self, obj) -> list[str]:
        return [name for name, _doc, req in self.LINKS if req and getattr(obj, name, None) is None]

    def step_inputs(self, obj) -> list:
        """The objects whose results ``compute`` receives, in order (default: the linked inputs)."""
        return self.upstream(obj)

    def restore(self, obj):
        """Rebuild the library result from the geometry saved in the document (RESTORABLE only)."""
        raise NotImplementedError

    def result(self):
        """The cached library result (None if not computed in this session)."""
        return self._cache[1] if self._cache else None

    def cached(self, sig: str) -> bool:
        return bool(self._cache) and self._cache[0] == sig

    def compute(self, cfg, tol, inputs: list, progress, cancel):
        """Run this object's library stage on plain data; may run in a worker thread."""
        return None

    def prepare(self, result):
        """Build the display geometry (Part shapes, meshes) of a result; runs in the worker thread
        right after compute() so the GUI thread only has to assign it."""
        return None

    def display(self, result):
        """The prepared geometry of the current result (prepared now if the worker did not)."""
        d = getattr(self, "_display", None)
        if d is not None and self._cache is not None and d[0] == self._cache[0]:
            return d[1]
        return self.prepare(result)

    def apply(self, obj, result) -> None:
        """Turn the stage result into the object's shapes and result properties (GUI thread)."""

    def execute(self, obj):
        t0 = time.perf_counter()
        try:
            steps = plan(obj)
            own = [s for s in steps if s.obj.Name == obj.Name]
            if steps:
                FreeCAD.Console.PrintLog(f"CitySeam {obj.Label}: running {[s.label for s in steps]} in recompute\n")
            run_steps(steps, console_progress(obj.Label), None)
            self.apply(obj, self.result())
            obj.Signature = self._cache[0] if self._cache else ""
            if own:
                obj.ElapsedSeconds = round(time.perf_counter() - t0, 3)
            obj.Status = "ok"
        except CitySeamError as exc:
            obj.Status = f"error: {exc}"
            FreeCAD.Console.PrintError(f"CitySeam {obj.Label}: {exc}\n")
            raise
        except Exception as exc:  # the Cancelled exception and internal errors
            obj.Status = f"error: {type(exc).__name__}: {exc}"
            raise


def chain(obj) -> list:
    """``obj`` and everything upstream of it through the CitySeam links, dependencies first."""
    out, seen = [], set()

    def visit(o):
        if o is None or o.Name in seen or not isinstance(getattr(o, "Proxy", None), StageProxy):
            return
        seen.add(o.Name)
        for up in o.Proxy.upstream(o):
            visit(up)
        out.append(o)

    visit(obj)
    return out


def find_site(obj):
    """The Site object at the root of ``obj``'s chain (None if there is none)."""
    for o in chain(obj):
        if o.Proxy.NOUN == "site":
            return o
    return None


def raw_config(obj) -> dict:
    """The nested config dict of ``obj``'s site: the sections of every object of the site, those
    up ``obj``'s own chain taking precedence (a stage may read a section a later object owns, e.g.
    closing the domain reads [mesh] max_size from the volume mesh)."""
    site = find_site(obj)
    mine = chain(obj)
    names = {o.Name for o in mine}
    others = [o for o in site_members(site) if o.Name not in names] if site is not None else []
    raw: dict = {}
    for o in others + mine:
        for section, values in o.Proxy.own_sections(o).items():
            raw.setdefault(section, {}).update(values)
    return raw


def base_dir(obj) -> str:
    """Relative paths are relative to the site's config file, else to the saved document."""
    site = find_site(obj)
    if site is not None and site.ConfigFile:
        return os.path.dirname(os.path.abspath(site.ConfigFile))
    if obj.Document.FileName:
        return os.path.dirname(obj.Document.FileName)
    return os.getcwd()


def build_config(obj):
    """The validated cityseam Config for ``obj``'s stage (raises ConfigError with every problem)."""
    missing = [f"{o.Label}.{name}" for o in chain(obj) for name in o.Proxy.missing_links(o)]
    if missing:
        raise CitySeamError(f"{obj.Label}: required input links are empty: {', '.join(missing)}")
    source = f"{obj.Document.Name}:{obj.Label}"
    return cs_config.from_dict(raw_config(obj), source=source, base_dir=base_dir(obj))


# keys only the export reads: changing them must not invalidate a mesh that took minutes
EXPORT_ONLY_KEYS = {("output", "dir"), ("output", "formats"), ("output", "surface_formats"), ("mesh", "formats")}


def signature(obj, _raw=None) -> str:
    """A hash of every input of ``obj``'s stage: the sections it reads (their input files' times
    too) and the signatures of the stages feeding it."""
    raw = raw_config(obj) if _raw is None else _raw
    p = obj.Proxy
    reads = {}
    for section in (p.READS if p.READS is not None else tuple(raw)):
        values = dict(raw.get(section, {}))
        if p.NOUN != "export":
            for sec, key in EXPORT_ONLY_KEYS:
                if sec == section:
                    values.pop(key, None)
        reads[section] = values
    ups = [signature(up, _raw) if up is not None else None for up in p.upstream(obj)]
    text = json.dumps([p.Type, obj.Name, reads, ups, _file_stamp(reads)], sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()


@dataclass
class Step:
    """One stage to run: the object, its validated config and the proxies feeding it."""

    obj: Any
    proxy: StageProxy
    label: str
    cfg: Any
    tol: Any
    sig: str
    inputs: list  # upstream proxies (None for empty links), in LINKS order


def dependents(obj) -> list:
    """The stage objects downstream of ``obj`` (FreeCAD recomputes them when ``obj`` changes)."""
    out = []
    for o in obj.Document.Objects:
        if o.Name != obj.Name and isinstance(getattr(o, "Proxy", None), StageProxy):
            if any(c.Name == obj.Name for c in chain(o)):
                out.append(o)
    return out


def plan_all(obj, force: bool = False) -> list[Step]:
    """The stages for ``obj`` and for everything downstream of it (a recompute would run those too)."""
    steps = plan(obj, force)
    seen = {s.obj.Name for s in steps}
    for dep in dependents(obj):
        for s in plan(dep):
            if s.obj.Name not in seen:
                seen.add(s.obj.Name)
                steps.append(s)
    return steps


def plan(obj, force: bool = False) -> list[Step]:
    """The stages (dependencies first) that must run so that ``obj`` has a fresh result.

    Demand-driven: a stage whose cached result matches its signature is not run, nor is anything
    it depends on; a restorable stage (the volume mesh) whose saved geometry matches its inputs
    is read back from the document instead of being recomputed. GUI thread only.
    """
    from cityseam import pipeline

    steps: list[Step] = []
    seen: set = set()

    def need(o, forced):
        if o is None or o.Name in seen or not isinstance(getattr(o, "Proxy", None), StageProxy):
            return
        seen.add(o.Name)
        p = o.Proxy
        if not p.HAS_STAGE:
            return
        sig = signature(o)
        if not forced and p.cached(sig):
            return
        if not forced and p.RESTORABLE and getattr(o, "Signature", "") == sig:
            try:
                p._cache = (sig, p.restore(o))
                p.restored = True
                return
            except Exception as exc:  # fall back to recomputing it
                FreeCAD.Console.PrintLog(f"CitySeam {o.Label}: not restored ({exc}); recomputing\n")
        inputs = p.step_inputs(o)
        for up in inputs:
            need(up, False)
        cfg = build_config(o)
        steps.append(Step(o, p, o.Label, cfg, pipeline.tolerances(cfg), sig,
                          [up.Proxy if up is not None else None for up in inputs]))

    need(obj, force)
    return steps


def run_steps(steps: list[Step], progress, cancel) -> None:
    """Run planned stages in order, caching each result in its proxy. Touches no document,
    so it may run in a worker thread. ``progress(message, fraction)`` gets the overall fraction."""
    n = max(1, len(steps))
    for i, step in enumerate(steps):
        def sub(message, fraction, _i=i, _label=step.label):
            progress(f"{_label}: {message}", (_i + max(0.0, min(1.0, fraction))) / n)

        sub("start", 0.0)
        inputs = [p.result() if p is not None else None for p in step.inputs]
        for p, up in zip(step.inputs, inputs):
            if p is not None and up is None and p.NEEDS_RESULT:
                raise CitySeamError(f"{step.label}: the input stage {p.NOUN} has no result")
        t0 = time.perf_counter()
        result = step.proxy.compute(step.cfg, step.tol, inputs, sub, cancel)
        step.proxy._cache = (step.sig, result)
        step.proxy._elapsed = time.perf_counter() - t0
        sub("preparing the display", 0.98)
        step.proxy._display = (step.sig, step.proxy.prepare(result))
        sub("done", 1.0)
        if cancel is not None:
            cancel.check()


StageProxy.NEEDS_RESULT = True


def stage_function(name: str):
    """``cityseam.pipeline.<name>``, or a clear error if this library does not have it yet."""
    from cityseam import pipeline

    func = getattr(pipeline, name, None)
    if func is None:
        raise CitySeamError(f"this CitySeam library has no pipeline.{name} yet (stage not available)")
    return func


def set_report(obj, data) -> None:
    """Store a stage report (dict) as JSON in obj.Report."""
    from cityseam.core.report import _jsonable

    obj.Report = json.dumps(_jsonable(data), indent=1, default=str)


def attach_view_provider(obj, module_name: str) -> None:
    """Attach the GUI view provider (only when the GUI is up)."""
    if FreeCAD.GuiUp:
        import importlib
        vp = importlib.import_module(f"freecad_workbench.viewproviders.{module_name}")
        vp.ViewProvider(obj.ViewObject)


def hide(*objs) -> None:
    """Hide inputs a new stage object replaces in the view (GUI only)."""
    if FreeCAD.GuiUp:
        for o in objs:
            if o is not None and getattr(o, "ViewObject", None) is not None:
                o.ViewObject.Visibility = False


def add_to_site(obj, site) -> None:
    """Nothing to do: the site's view provider claims every object whose chain leads to it."""


def site_members(site) -> list:
    """The stage objects of ``site`` (their chain leads to it), in document order."""
    return [o for o in site.Document.Objects
            if o is not site and isinstance(getattr(o, "Proxy", None), StageProxy) and find_site(o) is site]


def set_report_attr(obj, prop: str, data) -> None:
    """Store JSON-able data in the string property ``prop``."""
    from cityseam.core.report import _jsonable

    setattr(obj, prop, json.dumps(_jsonable(data), default=str))
