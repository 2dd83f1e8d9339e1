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

from typing import Callable, Generic, Iterator, TypeVar

from .types import OptionError

T = TypeVar("T")

__all__ = ["Registry"]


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
