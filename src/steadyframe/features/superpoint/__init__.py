"""``superpoint``: the SuperPoint channel (keypoints and descriptors of a small
convolutional network), run by onnxruntime from the shipped ONNX model.

The channel class is importable with neither onnxruntime nor torch installed;
constructing it without its runtime raises :class:`~steadyframe.types.OptionError`
saying how to install it.  PyTorch is needed only to train
(:mod:`.train`), to run ``.pt`` weights, and for ``deep_runtime="torch"``.
"""

from __future__ import annotations

from ._channel import DEFAULT_WEIGHTS, ONNX_WEIGHTS, SuperPointChannel, require_torch

__all__ = ["SuperPointChannel", "require_torch", "DEFAULT_WEIGHTS", "ONNX_WEIGHTS"]
