"""``none``: the smoothed path is the raw path (no stabilization)."""

from __future__ import annotations

from ._base import SMOOTHERS, Smoother, _IdentityStream

__all__ = ["IdentitySmoother"]


@SMOOTHERS.register("none")
class IdentitySmoother(Smoother):
    """No smoothing at any radius."""

    name = "none"

    @property
    def lag(self) -> int:
        return 0

    def _smooth(self, path):
        return path.copy()

    def _stream(self, lookahead):
        return _IdentityStream(lookahead)
