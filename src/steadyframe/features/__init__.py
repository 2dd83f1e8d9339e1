"""Feature channels: sources of frame-to-frame correspondences.

Every channel is registered in :data:`CHANNELS` under its name (``orb``,
``sift``, ``akaze``, ``klt``, ``superpoint``, ``aliked``, ``direct`` for
whole-frame alignment, ``auto`` to choose among them per frame) and built from a
:class:`~steadyframe.config.ChannelConfig` by :func:`make_channel`.  A channel
is stateful over a stream of 2-D uint8 analysis frames::

    ch = make_channel(ChannelConfig(name="orb"))
    ch.step(frame0)            # Correspondences.empty(n_keypoints)
    c = ch.step(frame1)        # c.src in frame0, c.dst in frame1

``pair(a, b)`` is ``reset(); step(a); step(b)``.  Feature channels also offer
``detect(gray) -> Features``.  Uniform or black frames give empty
correspondences.
"""

from __future__ import annotations

from ..config import ChannelConfig
from ._base import CHANNELS, Channel, FeatureChannel
from .akaze import AkazeChannel, akaze_factory
from .direct_align import DirectChannel
from .auto import AutoChannel  # noqa: F401  (after the channels it chooses from)
from .aliked import AlikedChannel  # noqa: F401  (torch imported on construction)
from .klt import KltChannel
from .orb import OrbChannel
from .sift import SiftChannel
from .superpoint import SuperPointChannel  # noqa: F401  (torch imported on construction)

__all__ = [
    "CHANNELS",
    "Channel",
    "FeatureChannel",
    "make_channel",
    "OrbChannel",
    "SiftChannel",
    "AkazeChannel",
    "KltChannel",
    "DirectChannel",
    "AutoChannel",
    "akaze_factory",
]


def make_channel(cfg: ChannelConfig | None = None) -> Channel:
    """The channel named ``cfg.name``, configured by ``cfg``.

    Unknown names raise :class:`~steadyframe.types.OptionError` listing the
    registered channels.
    """
    cfg = cfg if cfg is not None else ChannelConfig()
    return CHANNELS.get(cfg.name)(cfg)
