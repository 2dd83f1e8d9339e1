"""Name -> implementation registries for every swappable stage.

Each stage (channel, estimator, model, smoother, border policy) has one
:class:`Registry`.  Implementations register themselves beside their class::

    CHANNELS = Registry("channel")

    @CHANNELS.register("orb")
    class OrbChannel: ...

``CHANNELS.get("nope")`` raises :class:`~steadyframe.types.OptionError` naming
the known choices, so command-line choices and presets come from the registry.
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Callable, Generic, Iterator, TypeVar

from .types import OptionError

T = TypeVar("T")

__all__ = ["Registry", "import_submodules", "load_plugins"]

#: Entry-point group of third-party packages that register stages of their own.
PLUGIN_GROUP = "steadyframe.plugins"


class Registry(Generic[T]):
    """A mapping from names to implementations of one stage."""

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator that registers its target under ``name``."""

        def deco(obj: T) -> T:
            if name in self._items:
                raise ValueError(f"{self.kind} {name!r} registered twice")
            self._items[name] = obj
            return obj

        return deco

    def get(self, name: str) -> T:
        """The implementation named ``name``; OptionError listing known names if none."""
        try:
            return self._items[name]
        except KeyError:
            known = ", ".join(sorted(self._items)) or "(none)"
            raise OptionError(f"unknown {self.kind} {name!r}; choose one of: {known}") from None

    def names(self) -> list[str]:
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())


def import_submodules(package: str) -> None:
    """Import every module of ``package`` (not starting with ``_``), so each registers itself.

    A new stage is then one new file in its package: no list to extend.
    """
    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{package}.{info.name}")


_plugins_loaded = False


def load_plugins() -> list[str]:
    """Import the modules that installed packages declare under the ``steadyframe.plugins`` entry point.

    Returns their names; a plugin that fails to import is skipped with a
    warning (it never stops a run).  Loads once per process.
    """
    global _plugins_loaded
    if _plugins_loaded:
        return []
    _plugins_loaded = True
    import logging
    from importlib.metadata import entry_points

    names = []
    for ep in entry_points(group=PLUGIN_GROUP):
        try:
            ep.load()
            names.append(ep.name)
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the program
            logging.getLogger(__name__).warning("steadyframe plugin %s failed to load: %s", ep.name, exc)
    return names
