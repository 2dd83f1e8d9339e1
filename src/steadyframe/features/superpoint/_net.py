"""The SuperPoint network (DeTone, Malisiewicz & Rabinovich 2018; the mine-rescue paper §2.2).

Imports torch: import this module only after checking that torch is installed
(:func:`steadyframe.features.superpoint.require_torch`).  Inference needs no
torch: the channel runs the ONNX export of this network by default
(:mod:`.export_onnx`, :mod:`._runtime`).

Architecture, exactly as the original and the mine-rescue paper:

* shared VGG-style encoder: 3x3 convolutions 1->64, 64->64, pool, 64->64,
  64->64, pool, 64->128, 128->128, pool, 128->128, 128->128 (ReLU after each,
  three 2x max-pools: output at 1/8 resolution, 128 channels);
* detector head: 3x3 conv 128->256, ReLU, 1x1 conv 256->65; softmax over the
  65 channels (64 pixels of an 8x8 cell + a "no keypoint" dustbin), dustbin
  dropped, depth-to-space to a full-resolution heatmap;
* descriptor head: 3x3 conv 128->256, ReLU, 1x1 conv 256->256; the coarse map
  is sampled bilinearly at the keypoints and L2-normalised.

Parameter names are those of MagicLeap's ``superpoint_v1.pth``
(``conv1a`` ... ``conv4b``, ``convPa``, ``convPb``, ``convDa``, ``convDb``), so
that state dict loads as it is (:func:`load_weights`).
"""

from __future__ import annotations

import os

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["SuperPointNet", "CELL", "load_weights", "heatmap_from_logits", "sample_descriptors",
           "pixel_to_grid"]

#: Encoder stride: one detector cell is CELL x CELL pixels.
CELL = 8

_ENCODER = (("conv1a", 1, 64), ("conv1b", 64, 64), ("conv2a", 64, 64), ("conv2b", 64, 64),
            ("conv3a", 64, 128), ("conv3b", 128, 128), ("conv4a", 128, 128), ("conv4b", 128, 128))


class SuperPointNet(nn.Module):
    """SuperPoint: ``forward(x)`` with ``x`` (B, 1, H, W) float in [0, 1] returns
    ``(semi, desc)``: detector logits (B, 65, H/8, W/8) and the raw (not
    normalised) coarse descriptor map (B, 256, H/8, W/8).

    ``H`` and ``W`` should be multiples of 8 (the channel pads its input).
    """

    def __init__(self, descriptor_dim: int = 256):
        super().__init__()
        for name, cin, cout in _ENCODER:
            setattr(self, name, nn.Conv2d(cin, cout, kernel_size=3, stride=1, padding=1))
        self.convPa = nn.Conv2d(128, 256, kernel_size=3, stride=1, padding=1)
        self.convPb = nn.Conv2d(256, 65, kernel_size=1, stride=1, padding=0)
        self.convDa = nn.Conv2d(128, 256, kernel_size=3, stride=1, padding=1)
        self.convDb = nn.Conv2d(256, descriptor_dim, kernel_size=1, stride=1, padding=0)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        for i, (name, _, _) in enumerate(_ENCODER):
            x = F.relu(getattr(self, name)(x))
            if i in (1, 3, 5):
                x = F.max_pool2d(x, 2, 2)
        return x

    def forward(self, x: torch.Tensor):
        f = self.encode(x)
        semi = self.convPb(F.relu(self.convPa(f)))
        desc = self.convDb(F.relu(self.convDa(f)))
        return semi, desc


def heatmap_from_logits(semi: torch.Tensor) -> torch.Tensor:
    """(B, 65, Hc, Wc) logits -> (B, Hc*8, Wc*8) keypoint probability heatmap:
    softmax over the 65 channels, dustbin dropped, depth-to-space."""
    prob = torch.softmax(semi, dim=1)[:, :-1]
    return F.pixel_shuffle(prob, CELL)[:, 0]


def pixel_to_grid(xy: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """Pixel coordinates (x-y, pixel centres at integers) of a ``width`` x ``height``
    image -> ``grid_sample`` coordinates in [-1, 1] (``align_corners=False``)."""
    scale = torch.tensor([2.0 / width, 2.0 / height], dtype=xy.dtype, device=xy.device)
    return (xy + 0.5) * scale - 1.0


def sample_descriptors(desc: torch.Tensor, xy: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """Bilinear samples of the coarse descriptor map ``desc`` (1, D, Hc, Wc) at
    full-resolution pixel positions ``xy`` (N, 2), L2-normalised: (N, D)."""
    if xy.shape[0] == 0:
        return desc.new_zeros((0, desc.shape[1]))
    grid = pixel_to_grid(xy.to(desc.dtype), width, height).view(1, 1, -1, 2)
    d = F.grid_sample(desc, grid, mode="bilinear", align_corners=False, padding_mode="border")
    d = d[0, :, 0].t()
    return F.normalize(d, p=2, dim=1)


def _unwrap(state):
    if isinstance(state, dict):
        for key in ("state_dict", "model", "model_state_dict", "net"):
            if key in state and isinstance(state[key], dict):
                return state[key]
    return state


#: Key of the settings that ``train.py`` stores beside the state dict.
META_KEY = "steadyframe"

from ._runtime import DEFAULT_THRESHOLD  # noqa: E402  (SuperPoint's 0.015, for weights that store none)


def weights_meta(weights) -> dict:
    """Settings stored with a weights file by ``train.py`` (e.g. ``deep_threshold``); {} if none."""
    if isinstance(weights, (str, os.PathLike)):
        weights = torch.load(os.fspath(weights), map_location="cpu", weights_only=True)
    meta = weights.get(META_KEY) if isinstance(weights, dict) else None
    return dict(meta) if isinstance(meta, dict) else {}


def load_weights(net: SuperPointNet, weights) -> SuperPointNet:
    """Load a state dict (a path or a mapping) into ``net`` and return it.

    Accepts MagicLeap's ``superpoint_v1.pth`` layout (keys ``conv1a.weight`` ...
    ``convDb.bias``), with or without a ``module.`` prefix (DataParallel) or a
    wrapping ``{"state_dict": ...}``; fp16 tensors are cast to the net's dtype.
    A mismatch raises ``ValueError`` naming the missing/unexpected keys.
    """
    if isinstance(weights, (str, os.PathLike)):
        state = torch.load(os.fspath(weights), map_location="cpu", weights_only=True)
    else:
        state = weights
    state = _unwrap(state)
    if not isinstance(state, dict):
        raise ValueError("weights file holds no state dict")
    clean = {}
    for k, v in state.items():
        k = k[len("module."):] if k.startswith("module.") else k
        clean[k] = v
    own = net.state_dict()
    missing = sorted(set(own) - set(clean))
    unexpected = sorted(set(clean) - set(own))
    if missing or unexpected:
        raise ValueError(f"not a SuperPoint state dict: missing {missing[:4]}, unexpected {unexpected[:4]}")
    for k, v in clean.items():
        if tuple(v.shape) != tuple(own[k].shape):
            raise ValueError(f"SuperPoint weight {k} has shape {tuple(v.shape)}, expected {tuple(own[k].shape)}")
    net.load_state_dict({k: v.to(own[k].dtype) for k, v in clean.items()})
    return net
