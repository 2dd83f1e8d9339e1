"""bench ablation: seed 000's Table 4 rows on a tiny synthetic clip; the refinements themselves."""

from __future__ import annotations

import json

import numpy as np
import pytest

from steadyframe.bench import ablation as B
from steadyframe.cli import main
from steadyframe.config import ChannelConfig
from steadyframe.features import make_channel
from steadyframe.features._base import select_keypoints
from steadyframe.keypoints import nms_adaptive, nms_fixed

TINY = (("tiny", dict(jitter="vibration", intensity="high")),)


def test_rows_are_table_4s():
    assert tuple(name for name, _ in B.ABLATION_ROWS["orb"]) == B.ROW_NAMES
    for _, ov in B.ABLATION_ROWS["orb"]:
        ChannelConfig(name="orb", **ov)   # valid settings


def test_ablation_on_tiny_clip_returns_five_rows(tmp_path):
    res = B.run_ablation(["orb"], TINY, size=(256, 144), n_frames=8, workdir=tmp_path)
    assert [r["row"] for r in res["rows"]] == list(B.ROW_NAMES)
    for r in res["rows"]:
        assert r["psnr_db"] > 10 and 0 < r["ssim"] <= 1 and r["mean_inliers"] > 0
        assert r["jitter_px"] is None or r["jitter_px"] >= 0
    assert "full" in B.format_ablation(res)
    assert json.dumps(res)   # serialisable


def test_cli_ablation_json(capsys, monkeypatch):
    monkeypatch.setattr(B, "DEFAULT_CLIPS", TINY)
    import steadyframe._cli_bench as cb  # noqa: F401  (reads B.DEFAULT_CLIPS at call time)

    assert main(["bench", "ablation", "--frames", "6", "--size", "192x108", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["rows"]) == 5


def test_defaults_keep_behaviour():
    c = ChannelConfig()
    assert (c.border, c.top_k, c.nms) == (8, 0, "none")
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, (300, 2))
    s = rng.random(300)
    idx = select_keypoints(xy, s, (100, 100), c, k=50)
    inside = (xy[idx] >= 8).all() and (xy[idx] <= 91).all()
    assert len(idx) == 50 and inside


def test_border_topk_nms_options():
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 100, (400, 2))
    s = rng.random(400) + 0.01
    c = ChannelConfig(border=20, top_k=30, spread="none")
    idx = select_keypoints(xy, s, (100, 100), c)
    assert len(idx) == 30 and (xy[idx] >= 20).all() and (xy[idx] <= 79).all()
    keep = nms_fixed(xy, s, 5)
    d = np.abs(xy[keep][:, None] - xy[keep][None]).max(-1) + np.eye(len(keep)) * 99
    assert d.min() > 5
    a = nms_adaptive(xy, s, 5, threshold=0.0)
    assert 0 < len(a) < 400


def test_adaptive_nms_keeps_more_in_low_texture():
    rng = np.random.default_rng(2)
    xy = rng.uniform(0, 100, (600, 2))
    s = rng.uniform(1, 2, 600)
    tex = np.where(xy[:, 0] < 50, 40.0, 4.0)      # left half textured
    k = nms_adaptive(xy, s, 4, texture=tex, threshold=0.0)
    left, right = (xy[k, 0] < 50).sum(), (xy[k, 0] >= 50).sum()
    assert right > left


def test_orb_channel_with_all_refinements_matches(tmp_path):
    from steadyframe.bench.photos import load_photo
    import cv2

    img = cv2.cvtColor(cv2.resize(load_photo("astronaut"), (320, 320)), cv2.COLOR_BGR2GRAY)
    M = np.float32([[1, 0, 3], [0, 1, -2]])
    moved = cv2.warpAffine(img, M, (320, 320), borderMode=cv2.BORDER_REFLECT)
    ch = make_channel(ChannelConfig(name="orb", **dict(B.ABLATION_ROWS["orb"])["full"]))
    corr = ch.pair(img, moved)
    assert len(corr) > 20
    d = np.median(corr.dst - corr.src, axis=0)
    assert np.allclose(d, [3, -2], atol=0.2)
