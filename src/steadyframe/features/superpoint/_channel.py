"""The ``superpoint`` channel: SuperPoint keypoints and descriptors (seed 000).

* Input: the analysis frame (already reduced by the pipeline's analysis
  scale), optionally downscaled further to ``cfg.deep_width``, padded to a
  multiple of 8, run through :class:`~._net.SuperPointNet` under
  ``torch.inference_mode``.
* Candidates: 3x3 local maxima of the full-resolution heatmap above
  ``cfg.deep_threshold`` (0: the threshold stored with the weights, else
  0.015), refined to sub-pixel by a parabola through each peak
  and its neighbours.
* Seed 000 §2.3, each switchable in :class:`~steadyframe.config.ChannelConfig`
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
* Runtime (``cfg.deep_runtime``): PyTorch under ``inference_mode``, or the
  same network exported once to ONNX (in memory) and run by onnxruntime.
* Hybrid mode (``cfg.hybrid_interval = N > 0``): the network runs on a
  keyframe every N frames; in between, the keyframe's keypoints are tracked
  frame to frame by the ``klt`` channel (pyramidal LK + forward-backward
  check).  When fewer than ``min(klt_min_tracks, half the keyframe's
  keypoints)`` tracks survive, the current frame becomes a keyframe at once.

Torch is imported when the channel is constructed, never at import time.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from ...config import ChannelConfig
from ...types import Correspondences, Features, OptionError
from .._base import CHANNELS, MIN_SIDE, FeatureChannel, as_gray, network_input, select_keypoints

__all__ = ["SuperPointChannel", "require_torch", "onnx_session", "DEFAULT_WEIGHTS", "INSTALL_HINT", "ONNX_HINT"]

#: The weights shipped with steadyframe: trained by ``train.py`` on this project's
#: 2-core CPU with ALIKED as the teacher (docs/superpoint.md says how and what they reach).
DEFAULT_WEIGHTS = Path(__file__).with_name("steadyframe_superpoint_cpu.pt")

INSTALL_HINT = "the superpoint channel needs PyTorch: pip install 'steadyframe[deep]'"
ONNX_HINT = "deep_runtime='onnx' needs onnxruntime and onnx: pip install 'steadyframe[onnx]'"


def onnx_session(torch, net, threads: int | None = None):
    """``net`` exported to ONNX (in memory, any input size) and opened in onnxruntime (CPU).

    Raises OptionError with :data:`ONNX_HINT` when onnxruntime or onnx is missing.
    """
    try:
        import onnx  # noqa: F401  (the exporter writes through it)
        import onnxruntime as ort
    except ImportError:
        raise OptionError(ONNX_HINT) from None
    import io
    import warnings

    buf = io.BytesIO()
    x = torch.zeros(1, 1, 64, 64)
    kw = dict(input_names=["image"], output_names=["semi", "desc"],
              dynamic_axes={"image": {2: "h", 3: "w"}}, opset_version=17)
    net = net.float().cpu().eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            torch.onnx.export(net, (x,), buf, dynamo=False, **kw)
        except TypeError:  # torch < 2.5 has no ``dynamo`` switch
            torch.onnx.export(net, (x,), buf, **kw)
    so = ort.SessionOptions()
    if threads:
        so.intra_op_num_threads = int(threads)
    # idle worker threads sleep instead of spinning: the pipeline's decode and
    # encode threads need the cores between network runs
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(buf.getvalue(), so, providers=["CPUExecutionProvider"])


def require_torch():
    """The ``torch`` module, or OptionError with the one-line install hint."""
    try:
        import torch
    except ImportError:
        raise OptionError(INSTALL_HINT) from None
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

    def __init__(self, cfg: ChannelConfig | None = None, *, device: str | None = None,
                 threads: int | None = None, net=None):
        cfg = cfg if cfg is not None else ChannelConfig(name=self.name)
        # Seed 000: mutual nearest neighbours (with the ratio test).
        super().__init__(replace(cfg, mutual=True))
        torch = require_torch()
        from ._net import DEFAULT_THRESHOLD, SuperPointNet, load_weights, weights_meta

        self._torch = torch
        if threads:
            torch.set_num_threads(int(threads))
        self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        if net is None:
            path = self.cfg.weights or os.fspath(DEFAULT_WEIGHTS)
            if not self.cfg.weights and not Path(path).is_file():
                raise OptionError(f"the shipped superpoint weights are missing ({path}): reinstall steadyframe, "
                                  "or pass weights=PATH (MagicLeap's superpoint_v1.pth or your own)")
            if not Path(path).is_file():
                raise OptionError(f"superpoint weights not found: {path}")
            try:
                state = torch.load(os.fspath(path), map_location="cpu", weights_only=True)
                net = load_weights(SuperPointNet(), state)
            except (ValueError, RuntimeError, OSError, pickle.UnpicklingError) as exc:
                raise OptionError(f"cannot load superpoint weights {path}: {exc}") from None
            meta = weights_meta(state)
        else:
            meta = {}
        #: Detection threshold in use: the config's, else the weights', else 0.015.
        self.threshold = float(self.cfg.deep_threshold or meta.get("deep_threshold", DEFAULT_THRESHOLD))
        self._ort = None
        if self.cfg.deep_runtime == "onnx":
            self.device = "cpu"
            self._ort = onnx_session(torch, net, threads)
        self.net = net.to(self.device).eval()
        self._klt = None
        if self.cfg.hybrid_interval > 0:
            from ..klt import KltChannel

            # The inner tracker never re-detects: re-anchoring is ours.
            self._klt = KltChannel(replace(self.cfg, name="klt", klt_min_tracks=0))
        self.reset()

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
        """(heatmap (h, w) float32 numpy, coarse descriptor map tensor, scale) of a frame."""
        torch = self._torch
        g, scale = network_input(gray, int(self.cfg.deep_width))
        h, w = g.shape
        ph, pw = (-h) % 8, (-w) % 8
        if ph or pw:
            g = cv2.copyMakeBorder(g, 0, ph, 0, pw, cv2.BORDER_REFLECT_101)
        from ._net import heatmap_from_logits

        x = torch.from_numpy(g).to(self.device).float().div_(255.0)[None, None]
        with torch.inference_mode():
            if self._ort is not None:
                semi, desc = (torch.from_numpy(a) for a in self._ort.run(None, {"image": x.numpy()}))
            else:
                semi, desc = self.net(x)
            heat = heatmap_from_logits(semi)[0, :h, :w]
        return heat.float().cpu().numpy(), desc, scale, (g.shape[1], g.shape[0])

    def heatmap(self, gray: np.ndarray) -> np.ndarray:
        """Full-resolution keypoint probability map of the network's input frame."""
        return self._forward(as_gray(gray))[0]

    def _detect(self, gray: np.ndarray) -> Features:
        torch = self._torch
        heat, desc, scale, (pw, ph) = self._forward(gray)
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
        from ._net import sample_descriptors

        kp = torch.from_numpy(xy[idx]).to(desc.device)
        with torch.inference_mode():
            d = sample_descriptors(desc, kp, pw, ph)
        d = d.float().cpu().numpy().astype(np.float32)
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
        if klt._prev is None or klt._prev.shape != g.shape or min(g.shape) < MIN_SIDE:
            klt.reset()
            klt._prev = g.copy()
            klt._pts = self._anchor(g)
            return Correspondences.empty(len(klt._pts))
        corr = klt.step(g)                      # tracks prev -> g; klt._pts = survivors in g
        self._since_anchor += 1
        degraded = len(klt._pts) < min(c.klt_min_tracks, 0.5 * self._n_anchor)
        if self._since_anchor >= c.hybrid_interval or degraded:
            klt._pts = self._anchor(g)
        return Correspondences(corr.src, corr.dst, len(klt._pts), corr.distance)

    def pair(self, gray_a: np.ndarray, gray_b: np.ndarray) -> Correspondences:
        # Keyframe-to-keyframe by descriptors, whatever the hybrid setting.
        self.reset()
        FeatureChannel.step(self, gray_a)
        c = FeatureChannel.step(self, gray_b)
        self.reset()
        return c
