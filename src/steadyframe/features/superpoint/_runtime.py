"""Running the SuperPoint network: onnxruntime (the default, no PyTorch) or PyTorch.

Both runtimes take the network input, a (H, W) uint8 picture with H and W
multiples of 8, and return the same two arrays:

* ``heat``: (H, W) float32, the keypoint probability heatmap (softmax over the
  65 cell channels, dustbin dropped, depth-to-space);
* ``desc``: (256, H/8, W/8) float32, the raw coarse descriptor map.

:func:`sample_descriptors` then reads descriptors at keypoints (bilinear,
L2-normalised), in NumPy, so the two runtimes share every step after the
network.  This module imports neither torch nor onnxruntime at import time.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ...types import OptionError

__all__ = ["OnnxNet", "TorchNet", "sample_descriptors", "network_tensor", "ONNX_WEIGHTS",
           "ONNX_HINT", "DEFAULT_THRESHOLD", "THRESHOLD_KEY", "INPUT_NAME", "OUTPUT_NAMES"]

#: The shipped network as ONNX (written by ``python -m steadyframe.features.superpoint.export_onnx``
#: from the shipped PyTorch weights, which it mirrors exactly).
ONNX_WEIGHTS = Path(__file__).with_name("steadyframe_superpoint_cpu.onnx")

ONNX_HINT = "the superpoint channel runs on onnxruntime: pip install 'steadyframe[onnx]'"

#: SuperPoint's detection threshold, for weights that store none (MagicLeap's).
DEFAULT_THRESHOLD = 0.015

#: Metadata key (ONNX ``metadata_props``) of the calibrated detection threshold.
THRESHOLD_KEY = "deep_threshold"

#: Names of the ONNX graph's input and outputs.
INPUT_NAME = "image"
OUTPUT_NAMES = ("heat", "desc")


def network_tensor(g: np.ndarray) -> np.ndarray:
    """(H, W) uint8 -> (1, 1, H, W) float32 in [0, 1], the network's input."""
    return (g.astype(np.float32) / np.float32(255.0))[None, None]


class OnnxNet:
    """The network in onnxruntime (CPU): ``net(g) -> (heat, desc)``.

    ``model`` is an ``.onnx`` path or the model's bytes.  Raises OptionError
    with :data:`ONNX_HINT` when onnxruntime is missing, and a one-line
    OptionError when the file is not a SuperPoint model of this layout.
    """

    def __init__(self, model: bytes | str | os.PathLike, threads: int | None = None):
        try:
            import onnxruntime as ort
        except ImportError:
            raise OptionError(ONNX_HINT) from None
        so = ort.SessionOptions()
        if threads:
            so.intra_op_num_threads = int(threads)
        # idle worker threads sleep instead of spinning: the pipeline's decode and
        # encode threads need the cores between network runs
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        src = model if isinstance(model, bytes) else os.fspath(model)
        try:
            self.session = ort.InferenceSession(src, so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            where = "" if isinstance(model, bytes) else f" {src}"
            raise OptionError(f"cannot load superpoint ONNX model{where}: {str(exc).splitlines()[0][:160]}") from None
        names = ([i.name for i in self.session.get_inputs()], [o.name for o in self.session.get_outputs()])
        if names != ([INPUT_NAME], list(OUTPUT_NAMES)):
            raise OptionError(f"not a steadyframe superpoint ONNX model (inputs/outputs {names}, "
                              f"expected [{INPUT_NAME!r}] / {list(OUTPUT_NAMES)})")
        #: The model's metadata (``metadata_props``), e.g. :data:`THRESHOLD_KEY`.
        self.meta = dict(self.session.get_modelmeta().custom_metadata_map)

    @property
    def threshold(self) -> float | None:
        """The detection threshold stored with the model, or None."""
        v = self.meta.get(THRESHOLD_KEY)
        return float(v) if v else None

    def __call__(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        heat, desc = self.session.run(list(OUTPUT_NAMES), {INPUT_NAME: network_tensor(g)})
        return heat[0], desc[0]


class TorchNet:
    """The network in PyTorch (``device``, under ``inference_mode``): ``net(g) -> (heat, desc)``."""

    def __init__(self, torch, net, device: str = "cpu"):
        self._torch = torch
        self.device = device
        self.net = net.to(device).eval()

    def __call__(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        torch = self._torch
        from ._net import heatmap_from_logits

        x = torch.from_numpy(network_tensor(g)).to(self.device)
        with torch.inference_mode():
            semi, desc = self.net(x)
            heat = heatmap_from_logits(semi)[0]
        return heat.float().cpu().numpy(), desc[0].float().cpu().numpy()


def sample_descriptors(desc: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Descriptors at network-input pixel positions ``xy`` (N, 2): bilinear
    samples of the coarse map ``desc`` (D, Hc, Wc), L2-normalised, (N, D) float32.

    Cell ``(i, j)`` of the map is centred on pixel ``(8 j + 3.5, 8 i + 3.5)``;
    positions beyond the outer cell centres take the edge value (PyTorch's
    ``grid_sample`` with ``align_corners=False`` and border padding, as the
    original SuperPoint samples).
    """
    d_dim, hc, wc = desc.shape
    if len(xy) == 0:
        return np.zeros((0, d_dim), np.float32)
    u = np.clip((xy[:, 0].astype(np.float32) + 0.5) / 8.0 - 0.5, 0, wc - 1)
    v = np.clip((xy[:, 1].astype(np.float32) + 0.5) / 8.0 - 0.5, 0, hc - 1)
    x0, y0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
    x1, y1 = np.minimum(x0 + 1, wc - 1), np.minimum(y0 + 1, hc - 1)
    fx, fy = (u - x0)[:, None], (v - y0)[:, None]
    top = desc[:, y0, x0].T * (1 - fx) + desc[:, y0, x1].T * fx
    bottom = desc[:, y1, x0].T * (1 - fx) + desc[:, y1, x1].T * fx
    d = top * (1 - fy) + bottom * fy
    n = np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return np.ascontiguousarray(d / n, np.float32)
