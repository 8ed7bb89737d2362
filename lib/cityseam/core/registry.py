"""One registry class for everything chosen by name: union engines, export formats, volume meshers.

A :class:`Registry` maps a name (the word a user writes in the configuration, e.g. ``[buildings]
engine = "walk"`` or ``[mesh] formats = ["openfoam"]``) to an object (an engine class, a writer
function) plus free-form metadata (e.g. a file-name pattern). Modelled on meshio's
``register_format`` (one call per format, in the module that owns it) and trimesh's boolean
engines (which engines this machine can run, and why not the others):

* ``register(name, obj, available=check, **meta)``; ``obj`` may be the object itself or a lazy
  reference ``"package.module:attribute"``, imported on the first :meth:`Registry.lookup`, so that
  the names are known without importing heavy modules (the configuration validates against them);
* ``lookup(name)`` gives the object, or raises :class:`RegistryError` (a CitySeamError) naming the
  registry, the name and the allowed names -- or, for a registered name whose ``available`` check
  fails, saying why (e.g. "union engine 'occ' is unavailable: FreeCAD's Part module cannot be
  imported (...)");
* ``names()`` in registration order; ``available()`` = {name: None, or the reason it is unavailable}.

Duplicate names: registering a name that is already registered raises RegistryError unless
``replace=True`` (two plugins claiming one name is a mistake to report, not to resolve silently);
:meth:`Registry.replaced` swaps an entry for the length of a ``with`` block (tests, experiments).
"""
from __future__ import annotations

import contextlib
import importlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Optional

from .model import CitySeamError

__all__ = ["Registry", "RegistryError", "Entry", "module_check"]

Check = Callable[[], Optional[str]]


class RegistryError(CitySeamError, KeyError):
    """An unknown, unavailable or duplicate name in a registry.

    Also a KeyError, as the registries it replaces raised for unknown names; the message prints
    unquoted (KeyError would repr it).
    """

    __str__ = Exception.__str__


@dataclass
class Entry:
    """One registered name: the object (or its ``"module:attribute"`` reference), its check and metadata."""

    name: str
    obj: Any
    available: Optional[Check] = None
    meta: dict = field(default_factory=dict)


class Registry:
    """Names -> objects, in registration order, with an availability check per entry.

    ``kind`` names the registry in messages, singular and lower case ("union engine",
    "building export format").
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Entry] = {}

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {list(self._entries)})"

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._entries)

    def register(self, name: str, obj: Any, *, available: Optional[Check] = None, replace: bool = False,
                 **meta) -> None:
        """Make ``obj`` available as ``name``.

        ``obj``: the object, or a str ``"package.module:attribute"`` imported on first lookup.
        ``available``: None (always available) or a callable returning None when the entry can be
        used here, else a short reason (an exception it raises counts as the reason).
        ``meta``: anything the registry's user needs per name (see :meth:`meta`).
        Raises RegistryError when ``name`` is taken, unless ``replace`` (then the old entry goes).
        """
        if not isinstance(name, str) or not name:
            raise RegistryError(f"{self.kind} names must be non-empty strings, not {name!r}")
        if name in self._entries and not replace:
            old = self._entries[name].obj
            raise RegistryError(f"{self.kind} {name!r} is already registered ({_describe(old)}); "
                                f"pass replace=True to replace it")
        self._entries[name] = Entry(name, obj, available, dict(meta))

    def names(self) -> tuple[str, ...]:
        """Every registered name, available or not, in registration order."""
        return tuple(self._entries)

    def available(self) -> dict[str, Optional[str]]:
        """{name: None when usable here, else the reason it is not}, in registration order.

        Runs every entry's check (a check may be slow the first time, e.g. importing FreeCAD).
        """
        return {name: self._reason(entry) for name, entry in self._entries.items()}

    def meta(self, name: str) -> dict:
        """The metadata registered with ``name`` (raises RegistryError for an unknown name)."""
        return self._entry(name).meta

    def lookup(self, name: str) -> Any:
        """The object registered as ``name``, its reference imported if it was given as one.

        Raises RegistryError naming the registry, ``name`` and the allowed names when ``name`` is
        unknown, and saying why when the entry's ``available`` check fails.
        """
        entry = self._entry(name)
        reason = self._reason(entry)
        if reason is not None:
            raise RegistryError(f"{self.kind} {name!r} is unavailable: {reason}")
        if isinstance(entry.obj, str):
            entry.obj = _resolve(self.kind, name, entry.obj)
        return entry.obj

    @contextlib.contextmanager
    def replaced(self, name: str, obj: Any, *, available: Optional[Check] = None, **meta):
        """Within the ``with`` block, ``name`` is ``obj`` (registered if it was not); restored after."""
        old = self._entries.get(name)
        self.register(name, obj, available=available, replace=True, **meta)
        try:
            yield self
        finally:
            if old is None:
                self._entries.pop(name, None)
            else:
                self._entries[name] = old

    def _entry(self, name: str) -> Entry:
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise RegistryError(f"unknown {self.kind} {name!r}; allowed: {sorted(self._entries)}") from None

    @staticmethod
    def _reason(entry: Entry) -> Optional[str]:
        if entry.available is None:
            return None
        try:
            reason = entry.available()
        except Exception as exc:  # a failing check is a reason, not a crash of the lookup
            return f"{type(exc).__name__}: {exc}"
        return None if reason is None else str(reason)


def module_check(module: str, why: str = "") -> Check:
    """An ``available`` check: None when ``module`` can be found on sys.path, without importing it.

    ``module`` is a top-level name ("gmsh", "netgen"): find_spec of a dotted name would import its
    parent. Uses importlib.util.find_spec, so a module that must only ever be imported in a child process
    (netgen, which carries its own OpenCASCADE) is never imported by the check. ``why`` is appended
    to the reason (e.g. the package to install).
    """
    import importlib.util

    if not module or "." in module:
        raise ValueError(f"module_check takes a top-level module name (find_spec imports parents), not {module!r}")

    def check() -> Optional[str]:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError) as exc:  # e.g. in sys.modules with no __spec__
            found, detail = False, f"{exc}"
        else:
            detail = "not found on sys.path"
        if found:
            return None
        return f"the {module} module cannot be imported ({detail})" + (f"; {why}" if why else "")

    return check


def _describe(obj: Any) -> str:
    if isinstance(obj, str):
        return obj
    return f"{getattr(obj, '__module__', '?')}:{getattr(obj, '__qualname__', type(obj).__name__)}"


def _resolve(kind: str, name: str, ref: str) -> Any:
    """The object a ``"package.module:attribute"`` reference names."""
    module, sep, attr = ref.partition(":")
    if not sep or not module or not attr:
        raise RegistryError(f"{kind} {name!r}: the reference {ref!r} is not of the form 'package.module:attribute'")
    try:
        obj = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        raise RegistryError(f"{kind} {name!r}: cannot import {module} ({exc})") from exc
    try:
        for part in attr.split("."):
            obj = getattr(obj, part)
    except AttributeError:
        raise RegistryError(f"{kind} {name!r}: {module} has no attribute {attr!r}") from None
    return obj
