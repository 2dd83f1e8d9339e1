"""The ``superpoint`` channel: SuperPoint keypoints and descriptors (the mine-rescue paper).

* Input: the analysis frame (already reduced by the pipeline's analysis
  scale), downscaled further to ``cfg.deep_width`` when wider (0, the default:
  :attr:`SuperPointChannel.default_width`, 256 px), padded to a multiple of 8,
  run through the network (:mod:`._runtime`).
* Runtime (``cfg.deep_runtime``): ``onnx`` (the default) runs the shipped ONNX
  model (``steadyframe_superpoint_cpu.onnx``, exported from the shipped weights
  by :mod:`.export_onnx`) in onnxruntime and needs no PyTorch; custom
  ``weights`` may be an ``.onnx`` file, or a ``.pt`` file exported on the fly
  (that needs PyTorch).  ``torch`` runs :class:`~._net.SuperPointNet` in
  PyTorch under ``inference_mode`` (on CUDA when available).
* Candidates: 3x3 local maxima of the full-resolution heatmap above
  ``cfg.deep_threshold`` (0: the threshold stored with the weights or the ONNX
  model, else 0.015), refined to sub-pixel by a parabola through each peak
  and its neighbours.
* the mine-rescue paper §2.3, each switchable in :class:`~steadyframe.config.ChannelConfig`
  (shared with the other channels, :func:`~steadyframe.features._base.select_keypoints`):
  NMS (``nms``: ``fixed`` or texture/brightness-``adaptive`` radius with a
  dynamic threshold), border removal (``border``), Top-K (``top_k``), then the
  spread down to ``max_keypoints``.
* Descriptors: the coarse descriptor map sampled bilinearly at the keypoints,
  L2-normalised (256-D float32).
* Matching: mutual nearest neighbours with Lowe's ratio test
  (:func:`steadyframe.matching.match`, always ``mutual``), each match's
  position in the current frame then refined by a Lucas-Kanade step
  (``refine_window`` 15 px, moves over ``refine_max_shift`` 6 px dropped).  For unit vectors
  ``|a - b|^2 = 2 - 2 cos(a, b)``, so nearest by L2 is nearest by cosine
  similarity.
* Hybrid mode (``cfg.hybrid_interval = N > 0``; the default is N = 5, which
  runs end to end about 3.5 times as fast as the network on every frame with
  the same residual jitter, see docs/benchmarks.md; ``0`` runs the network on
  every frame and matches descriptors): the network runs on a
  keyframe every N frames; in between, the keyframe's keypoints are tracked
  frame to frame by the ``klt`` channel's tracker (pyramidal LK +
  forward-backward check, :meth:`~steadyframe.features.klt.KltChannel.track`).  When fewer than ``min(klt_min_tracks, half the keyframe's
  keypoints)`` tracks survive, the current frame becomes a keyframe at once.

Torch is imported only by the ``torch`` runtime and for ``.pt`` weights, never
at import time; onnxruntime only when the channel is constructed.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from ...config import ChannelConfig
from ...types import Correspondences, Features, OptionError
from .._base import CHANNELS, FeatureChannel, as_gray, network_input, select_keypoints
from ._runtime import DEFAULT_THRESHOLD, ONNX_HINT, ONNX_WEIGHTS, OnnxNet, TorchNet, sample_descriptors

__all__ = ["SuperPointChannel", "require_torch", "DEFAULT_WEIGHTS", "ONNX_WEIGHTS", "INSTALL_HINT",
           "ONNX_HINT"]

#: The weights shipped with steadyframe: trained by ``train.py`` on a 2-core CPU
#: with ALIKED as the teacher (docs/superpoint.md says how and what they reach).
#: :data:`ONNX_WEIGHTS` is the same network as ONNX, which the channel runs by default.
DEFAULT_WEIGHTS = Path(__file__).with_name("steadyframe_superpoint_cpu.pt")

INSTALL_HINT = "{} needs PyTorch: pip install 'steadyframe[deep]'"


def require_torch(purpose: str = "the superpoint channel's PyTorch runtime (deep_runtime='torch')"):
    """The ``torch`` module, or OptionError with the one-line install hint for ``purpose``."""
    try:
        import torch
    except ImportError:
        raise OptionError(INSTALL_HINT.format(purpose)) from None
    return torch


def _subpixel(heat: np.ndarray, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
    """Parabola-vertex offsets (in [-0.5, 0.5]) of peaks at integer (ix, iy)."""
    h, w = heat.shape
    xl, xr = np.clip(ix - 1, 0, w - 1), np.clip(ix + 1, 0, w - 1)
    yu, yd = np.clip(iy - 1, 0, h - 1), np.clip(iy + 1, 0, h - 1)
    c = heat[iy, ix]
    dx_den = heat[iy, xl] - 2 * c + heat[iy, xr]
    dy_den = heat[yu, ix] - 2 * c + heat[yd, ix]
    with np.errstate(divide="ignore", invalid="ignore"):
        dx = np.where(dx_den < 0, 0.5 * (heat[iy, xl] - heat[iy, xr]) / dx_den, 0.0)
        dy = np.where(dy_den < 0, 0.5 * (heat[yu, ix] - heat[yd, ix]) / dy_den, 0.0)
    return np.c_[np.clip(dx, -0.5, 0.5), np.clip(dy, -0.5, 0.5)].astype(np.float32)


@CHANNELS.register("superpoint")
class SuperPointChannel(FeatureChannel):
    name = "superpoint"
    binary = False
    descriptor_size = 256
    #: Sub-pixel refinement of heatmap peaks (parabola fit).
    subpixel = True
    #: Matches are refined by one Lucas-Kanade step (as ORB's and AKAZE's): the
    #: coarse (1/8-resolution) descriptors match the right place to within a
    #: few pixels even where the two frames' keypoints are not the same pixel,
    #: so the window is wider and the allowed move larger than theirs.
    refine_window = 15
    refine_max_shift = 6.0
    #: Network input width when ``cfg.deep_width`` is 0: frames wider than this
    #: are reduced to it.  At 256 px the default (hybrid) mode runs end to end
    #: about 1.8 times as fast as at the 400 px analysis width on 640x360 clips,
    #: with the same residual jitter (docs/benchmarks.md, "Defaults of the
    #: superpoint channel"); a ``deep_width`` at least the analysis width runs
    #: the network on the whole analysis frame.
    default_width = 256

    def __init__(self, cfg: ChannelConfig | None = None, *, device: str | None = None,
                 threads: int | None = None, net=None):
        """``net``: a SuperPointNet (PyTorch) to run instead of ``cfg.weights``;
        ``device``: the PyTorch device (``torch`` runtime; default CUDA when
        available); ``threads``: CPU threads of the runtime."""
        cfg = cfg if cfg is not None else ChannelConfig(name=self.name)
        # the mine-rescue paper: mutual nearest neighbours (with the ratio test).
        super().__init__(replace(cfg, mutual=True))
        c = self.cfg
        stored: float | None = None
        #: The PyTorch network (``torch`` runtime), else None.
        self.net = None
        if c.deep_runtime == "onnx":
            self.device = "cpu"
            if net is None and (not c.weights or c.weights.lower().endswith(".onnx")):
                path = c.weights or os.fspath(ONNX_WEIGHTS)
                if not Path(path).is_file():
                    raise OptionError(f"the shipped superpoint model is missing ({path}): reinstall steadyframe"
                                      if not c.weights else f"superpoint weights not found: {path}")
                self._run = OnnxNet(path, threads)
                stored = self._run.threshold
            else:
                if net is None:
                    net, stored = self._torch_net(c.weights, convert_hint=True)
                from .export_onnx import export

                self._run = OnnxNet(export(net), threads)
        else:
            if net is None and c.weights.lower().endswith(".onnx"):
                raise OptionError(f"{c.weights} is an ONNX model: run it with deep_runtime='onnx'")
            torch = require_torch()
            if threads:
                torch.set_num_threads(int(threads))
            if net is None:
                net, stored = self._torch_net(c.weights or os.fspath(DEFAULT_WEIGHTS))
            self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
            self._run = TorchNet(torch, net, self.device)
            self.net = self._run.net
        #: Detection threshold in use: the config's, else the weights', else 0.015.
        self.threshold = float(c.deep_threshold or stored or DEFAULT_THRESHOLD)
        self._klt = None
        if c.hybrid_interval > 0:
            from ..klt import KltChannel

            self._klt = KltChannel(replace(c, name="klt"))
        self.reset()

    @staticmethod
    def _torch_net(path: str, convert_hint: bool = False):
        """(SuperPointNet, stored threshold or None) of a ``.pt`` file; needs PyTorch
        (``convert_hint``: the error without it says how to make an ``.onnx`` instead)."""
        if path and not Path(path).is_file():
            if path == os.fspath(DEFAULT_WEIGHTS):
                raise OptionError(f"the shipped superpoint weights are missing ({path}): reinstall steadyframe")
            raise OptionError(f"superpoint weights not found: {path}")
        if convert_hint:
            try:
                import torch  # noqa: F401
            except ImportError:
                raise OptionError(f"superpoint weights {path} are a PyTorch file: running them needs PyTorch "
                                  "(pip install 'steadyframe[deep]'), or convert them once to .onnx with "
                                  f"python -m steadyframe.features.superpoint.export_onnx --weights {path} "
                                  "--out FILE.onnx") from None
        from .export_onnx import load_torch_net

        net, meta = load_torch_net(path)
        return net, meta.get("deep_threshold")

    def __repr__(self) -> str:
        c = self.cfg
        return (f"SuperPointChannel(max_keypoints={c.max_keypoints}, nms={c.nms!r}, border={c.border}, "
                f"top_k={c.top_k}, hybrid_interval={c.hybrid_interval}, device={self.device!r}, "
                f"runtime={c.deep_runtime!r})")

    def reset(self) -> None:
        super().reset()
        self._since_anchor = 0
        self._n_anchor = 0
        self.keyframes = 0
        if self._klt is not None:
            self._klt.reset()

    # -- network -------------------------------------------------------------
    def _forward(self, gray: np.ndarray):
        """(heatmap (h, w), coarse descriptor map (256, ph/8, pw/8), scale, (pw, ph)) of a
        frame: float32 NumPy arrays, the network input padded to (pw, ph)."""
        g, scale = network_input(gray, int(self.cfg.deep_width) or self.default_width)
        h, w = g.shape
        ph, pw = (-h) % 8, (-w) % 8
        if ph or pw:
            g = cv2.copyMakeBorder(g, 0, ph, 0, pw, cv2.BORDER_REFLECT_101)
        heat, desc = self._run(np.ascontiguousarray(g))
        return np.ascontiguousarray(heat[:h, :w], np.float32), desc, scale, (g.shape[1], g.shape[0])

    def heatmap(self, gray: np.ndarray) -> np.ndarray:
        """Full-resolution keypoint probability map of the network's input frame."""
        return self._forward(as_gray(gray))[0]

    def _detect(self, gray: np.ndarray) -> Features:
        heat, desc, scale, _ = self._forward(gray)
        c = self.cfg
        peak = (heat >= np.float32(self.threshold)) & (heat >= cv2.dilate(heat, np.ones((3, 3), np.uint8)))
        iy, ix = np.nonzero(peak)
        if ix.size == 0:
            return self._empty_features()
        s = heat[iy, ix].astype(np.float32)
        xy = np.c_[ix, iy].astype(np.float32)
        if self.subpixel:
            xy += _subpixel(heat, ix, iy)
        # positions in analysis-frame pixels (for NMS/border/spread)
        xy_a = (xy + 0.5) / scale - 0.5 if scale != 1.0 else xy
        h, w = gray.shape
        idx = select_keypoints(xy_a, s, (w, h), c, gray=gray)
        if idx.size == 0:
            return self._empty_features()
        d = sample_descriptors(desc, xy[idx])
        return Features(np.ascontiguousarray(xy_a[idx], np.float32), s[idx], d, False)

    # -- stream --------------------------------------------------------------
    def step(self, gray: np.ndarray) -> Correspondences:
        if self._klt is None:
            return super().step(gray)
        return self._hybrid_step(as_gray(gray))

    def _anchor(self, g: np.ndarray) -> np.ndarray:
        f = self.detect(g)
        self._since_anchor = 0
        self._n_anchor = len(f)
        self.keyframes += 1
        return np.ascontiguousarray(f.xy, np.float32)

    def _hybrid_step(self, g: np.ndarray) -> Correspondences:
        klt, c = self._klt, self.cfg
        if not klt.ready(g):
            klt.seed(g, self._anchor(g))
            return Correspondences.empty(len(klt.points))
        corr = klt.track(g)                     # the keyframe's keypoints that survive, now in g
        self._since_anchor += 1
        degraded = len(corr.dst) < min(c.klt_min_tracks, 0.5 * self._n_anchor)
        if self._since_anchor >= c.hybrid_interval or degraded:
            klt.seed(g, self._anchor(g))
        return Correspondences(corr.src, corr.dst, len(klt.points), corr.distance)

    def pair(self, gray_a: np.ndarray, gray_b: np.ndarray) -> Correspondences:
        # Keyframe-to-keyframe by descriptors, whatever the hybrid setting.
        self.reset()
        FeatureChannel.step(self, gray_a)
        c = FeatureChannel.step(self, gray_b)
        self.reset()
        return c
