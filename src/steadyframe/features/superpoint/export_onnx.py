"""Export SuperPoint weights to the ONNX model that the ``superpoint`` channel runs.

Run it as::

    python -m steadyframe.features.superpoint.export_onnx                  # the shipped weights
    python -m steadyframe.features.superpoint.export_onnx --weights mine.pt --out mine.onnx

It needs PyTorch and onnx (``pip install 'steadyframe[deep]'``); the model it
writes needs only onnxruntime.  The graph takes ``image`` (1, 1, H, W) float32
in [0, 1] (H and W any multiples of 8) and returns ``heat`` (1, H, W), the
keypoint heatmap, and ``desc`` (1, 256, H/8, W/8), the coarse descriptor map
(:mod:`._runtime` says how the channel reads them).  The detection threshold
stored with the weights (``train.py`` calibrates it) is stored with the model
as metadata (``deep_threshold``), so both runtimes detect with the same one.

By default the weights are stored as float16 and cast to float32 inside the
graph (onnxruntime folds the casts when it loads the model, so it computes in
float32): half the size, and no loss for the shipped weights, which are float16
values already.  Before writing, the model is run by onnxruntime on a test
photograph and compared with PyTorch; a difference above the tolerance is an
error (``--fp32`` stores float32 weights instead).
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from ...types import OptionError, SteadyframeError
from ._channel import DEFAULT_WEIGHTS, require_torch
from ._runtime import DEFAULT_THRESHOLD, INPUT_NAME, ONNX_WEIGHTS, OUTPUT_NAMES, THRESHOLD_KEY

__all__ = ["export", "load_torch_net", "main", "TOLERANCE"]

#: Largest differences allowed between onnxruntime and PyTorch on the test
#: photograph: heatmap probability, descriptor-map value.
TOLERANCE = {"heat": 1e-4, "desc": 1e-3}


def load_torch_net(path: str | os.PathLike):
    """(SuperPointNet in eval mode, the settings stored with it) from a ``.pt`` file.

    Raises OptionError (one line) when the file is missing or holds no SuperPoint state dict.
    """
    torch = require_torch("reading superpoint .pt weights")
    import pickle

    from ._net import SuperPointNet, load_weights, weights_meta

    if not Path(path).is_file():
        raise OptionError(f"superpoint weights not found: {path}")
    try:
        state = torch.load(os.fspath(path), map_location="cpu", weights_only=True)
        net = load_weights(SuperPointNet(), state)
    except (ValueError, RuntimeError, OSError, pickle.UnpicklingError) as exc:
        raise OptionError(f"cannot load superpoint weights {path}: {str(exc).splitlines()[0]}") from None
    return net.float().eval(), weights_meta(state)


def export(net, *, half: bool = False, meta: dict | None = None) -> bytes:
    """The ONNX model (bytes) of a SuperPointNet, for any input size (multiples of 8).

    ``half`` stores the weights as float16 (cast to float32 in the graph) and
    ``meta`` adds ``metadata_props`` (strings); both need the onnx package.
    Plain export needs only PyTorch.
    """
    torch = require_torch("exporting superpoint to ONNX")
    from ._net import heatmap_from_logits

    class _HeatDesc(torch.nn.Module):
        def __init__(self, net):
            super().__init__()
            self.net = net

        def forward(self, image):
            semi, desc = self.net(image)
            return heatmap_from_logits(semi), desc

    buf = io.BytesIO()
    model = _HeatDesc(net.float().cpu().eval()).eval()
    kw = dict(input_names=[INPUT_NAME], output_names=list(OUTPUT_NAMES), opset_version=17,
              dynamic_axes={INPUT_NAME: {2: "h", 3: "w"}, "heat": {1: "h", 2: "w"},
                            "desc": {2: "hc", 3: "wc"}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        x = torch.zeros(1, 1, 64, 64)
        try:
            try:
                torch.onnx.export(model, (x,), buf, dynamo=False, **kw)
            except TypeError:  # torch < 2.5 has no ``dynamo`` switch
                torch.onnx.export(model, (x,), buf, **kw)
        except Exception as exc:  # the exporter's own error types vary across torch versions
            raise OptionError(f"cannot export superpoint to ONNX with torch {torch.__version__}: "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}") from None
    data = buf.getvalue()
    if not half and not meta:
        return data
    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError:
        raise OptionError("writing a superpoint ONNX file needs the onnx package: pip install onnx") from None
    m = onnx.load_from_string(data)
    if half:
        g = m.graph
        casts = []
        for i, init in enumerate(g.initializer):
            if init.data_type != TensorProto.FLOAT or len(init.dims) == 0:
                continue
            a = numpy_helper.to_array(init)
            h = numpy_helper.from_array(a.astype(np.float16), init.name + "_fp16")
            casts.append(helper.make_node("Cast", [h.name], [init.name], to=TensorProto.FLOAT,
                                          name=f"cast_weight_{i}"))
            g.initializer[i].CopyFrom(h)
        for n in reversed(casts):
            g.node.insert(0, n)
    for k, v in (meta or {}).items():
        entry = m.metadata_props.add()
        entry.key, entry.value = str(k), str(v)
    onnx.checker.check_model(m)
    return m.SerializeToString()


def _compare(net, model: bytes) -> dict:
    """Largest |onnxruntime - PyTorch| of heat and desc on a test photograph."""
    import cv2

    from ...bench.photos import load_photo
    from ._runtime import OnnxNet, TorchNet

    torch = require_torch()
    g = cv2.resize(cv2.cvtColor(load_photo("camera"), cv2.COLOR_BGR2GRAY), (320, 240),
                   interpolation=cv2.INTER_AREA)
    a, b = TorchNet(torch, net, "cpu")(g), OnnxNet(model, threads=1)(g)
    return {name: float(np.abs(x - y).max()) for name, x, y in zip(OUTPUT_NAMES, a, b)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m steadyframe.features.superpoint.export_onnx",
                                description="Export SuperPoint weights (.pt) to the ONNX model "
                                            "the superpoint channel runs with onnxruntime.")
    p.add_argument("--weights", default=str(DEFAULT_WEIGHTS), help="PyTorch weights (default: the shipped ones)")
    p.add_argument("--out", default=str(ONNX_WEIGHTS), help="ONNX file to write (default: the shipped model)")
    p.add_argument("--fp32", action="store_true", help="store float32 weights (default: float16)")
    args = p.parse_args(argv)
    try:
        net, stored = load_torch_net(args.weights)
        threshold = float(stored.get("deep_threshold") or DEFAULT_THRESHOLD)
        meta = {THRESHOLD_KEY: repr(threshold), "weights": Path(args.weights).name,
                "producer": "steadyframe.features.superpoint.export_onnx"}
        model = export(net, half=not args.fp32, meta=meta)
        diff = _compare(net, model)
        bad = {k: v for k, v in diff.items() if v > TOLERANCE[k]}
        if bad:
            raise OptionError(f"the ONNX model departs from PyTorch by {bad} (tolerance {TOLERANCE}); "
                              "try --fp32")
        out = Path(args.out)
        if not out.parent.is_dir():
            raise OptionError(f"cannot write {out}: directory {out.parent} does not exist")
        out.write_bytes(model)
    except SteadyframeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({len(model) / 1e6:.2f} MB, {'fp32' if args.fp32 else 'fp16'} weights, "
          f"{THRESHOLD_KEY}={threshold:g}); max |onnxruntime - torch|: heat {diff['heat']:.2e}, "
          f"desc {diff['desc']:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
