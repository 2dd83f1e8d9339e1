"""``superpoint``: seed 000's deep channel (SuperPoint), optional PyTorch.

The channel class is importable without torch; constructing it without torch
raises :class:`~steadyframe.types.OptionError` saying how to install it.
"""

from __future__ import annotations

from ._channel import DEFAULT_WEIGHTS, SuperPointChannel, require_torch

__all__ = ["SuperPointChannel", "require_torch", "DEFAULT_WEIGHTS"]
