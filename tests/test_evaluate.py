"""steadyframe.evaluate: documented keys, no NaN, stabilized beats shaky, bad input."""

from __future__ import annotations

import json
import math

import av
import cv2
import numpy as np
import pytest

from steadyframe.api import stabilize
from steadyframe.bench.synth import SynthSpec, synthesize, write_clip
from steadyframe.evaluate import evaluate
from steadyframe.types import InputError, OptionError


SMALL = dict(size=(240, 136), n_frames=30, path="pan", jitter="vibration", intensity="high", seed=5)


def no_nan(text: str):
    def bad(c):
        raise ValueError(f"{c} in JSON")

    return json.loads(text, parse_constant=bad)


def write_video(path, frames, fps=30, options=None):
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=fps, options=options or {})
        s.width, s.height, s.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
        for f in frames:
            for p in s.encode(av.VideoFrame.from_ndarray(f, format="bgr24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    return path


def make_clip(folder, **spec):
    paths = write_clip(synthesize(SynthSpec(**spec)), folder)
    return dict(paths)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("eval")
    clip = make_clip(d, **SMALL)
    stab = d / "stab.mp4"
    stabilize(clip["shaky"], stab)
    return {**clip, "stab": stab, "dir": d}


@pytest.fixture(scope="module")
def full(small):
    return evaluate(small["stab"], small["shaky"], ideal=small["ideal"])


def test_stabilized_is_steadier_than_shaky(full):
    v, r = full["video"], full["reference"]
    assert full["frames"] == 30
    assert v["itf_db"] > r["itf_db"] + 1.0
    assert v["interframe"]["ssim_mean"] > r["interframe"]["ssim_mean"]
    assert v["motion"]["mean_displacement_px"] < r["motion"]["mean_displacement_px"]
    assert r["motion"]["intensity"] == "high"
    j = full["residual_jitter"]
    assert j["video_px"] < j["reference_px"] and j["removed_pct"] > 50
    # measured on the frames themselves, not taken from the stabilizer's own path
    assert v["output_motion"]["roughness_px"] < 0.5 * r["output_motion"]["roughness_px"]


def test_documented_keys_and_no_nan(full):
    doc = no_nan(json.dumps(full))
    assert doc["format"] == "steadyframe-evaluate" and doc["version"] == 1
    assert set(doc) >= {"inputs", "frames", "settings", "video", "reference", "comparison", "bundled",
                        "residual_jitter", "per_frame", "flags", "seconds"}
    for clip in ("video", "reference"):
        c = doc[clip]
        assert set(c) >= {"interframe", "itf_db", "itf_whole_frame_db", "edge_density_mean",
                          "sharpness_mean", "black_border_mean", "black_border_max", "motion",
                          "registration", "output_motion", "textured"}
        assert set(c["output_motion"]) == {"roughness_px", "hf_jitter_px", "failed_pairs"}
        assert set(c["interframe"]) >= {"pairs", "mse_mean", "psnr_mean_db", "ssim_mean"}
        assert set(c["motion"]) >= {"mean_displacement_px", "intensity", "segments", "segment_frames"}
        assert c["motion"]["segments"] and len(c["motion"]["segments"]) == math.ceil(29 / 30)
        reg = c["registration"]
        assert set(reg) >= {"mean_rmscd", "variability", "reliability", "criterion"}
        assert 0 <= reg["reliability"] <= 1 and reg["criterion"] == "rmscd <= unregistered"
        pf = doc["per_frame"][clip]
        assert len(pf["interframe_psnr_db"]) == len(pf["rmscd"]) == 29
        assert len(pf["edge_density"]) == len(pf["trajectory"]["angle_deg"]) == 30
    b = doc["bundled"]
    assert set(b) >= {"cropping", "cropping_area", "distortion", "distortion_mean",
                      "stability_translation", "stability_rotation", "stability_mean",
                      "stability_min", "sampling"}
    assert b["sampling"]["stability_window"] == [0, 30]
    assert 0 < b["cropping"] <= 1.2 and 0 < b["distortion"] <= 1
    assert len(doc["per_frame"]["comparison"]["ssim"]) == 30
    assert doc["settings"]["registration_criterion"]


def test_without_reference(small):
    r = evaluate(small["shaky"], max_frames=20, bundled=False)
    no_nan(json.dumps(r))
    assert r["frames"] == 20 and r["reference"] is None and r["bundled"] is None
    assert r["comparison"] is None and r["residual_jitter"] is None
    assert r["video"]["motion"]["intensity"] == "high"


def test_long_clip_bundled_subsampling(small):
    r = evaluate(small["stab"], small["shaky"], bundled_window=16, bundled_samples=5)
    s = r["bundled"]["sampling"]
    assert s["stability_window"] == [7, 23]
    assert len(s["crop_distortion_frames"]) == 5 and s["crop_distortion_frames"][-1] == 29
    assert r["bundled"]["stability_mean"] is not None


def test_texture_free_is_flagged_not_nan(tmp_path):
    flat = write_video(tmp_path / "flat.mp4", [np.full((64, 96, 3), 120, np.uint8)] * 15)
    r = evaluate(flat, flat)
    doc = no_nan(json.dumps(r))
    assert doc["video"]["textured"] is False
    assert doc["video"]["motion"]["intensity"] is None
    assert doc["video"]["registration"]["mean_rmscd"] is None
    assert doc["bundled"]["cropping"] is None and doc["bundled"]["stability_mean"] is None
    assert any("no texture" in f for f in doc["flags"])


def test_all_black_video(tmp_path):
    black = write_video(tmp_path / "black.mp4", [np.zeros((64, 96, 3), np.uint8)] * 6)
    doc = no_nan(json.dumps(evaluate(black, black, bundled=False)))
    assert doc["video"]["black_border_mean"] == 1.0
    assert doc["comparison"]["mse_mean"] is None
    assert doc["flags"]


def test_one_frame_video(tmp_path):
    one = write_video(tmp_path / "one.mp4", [np.full((64, 96, 3), 99, np.uint8)])
    with pytest.raises(InputError, match="at least 2"):
        evaluate(one)


def test_size_mismatch(small, tmp_path):
    other = write_video(tmp_path / "o.mp4", [np.zeros((64, 96, 3), np.uint8)] * 30)
    with pytest.raises(InputError, match="same size"):
        evaluate(small["stab"], other)


def test_length_mismatch_error_or_trim(small, tmp_path):
    clip = synthesize(SynthSpec(**{**SMALL, "n_frames": 24}))
    short = write_clip(clip, tmp_path)["shaky"]
    with pytest.raises(InputError, match="lengths differ.*--trim"):
        evaluate(small["stab"], short)
    r = evaluate(small["stab"], short, trim=True, bundled=False)
    assert r["frames"] == 24
    assert any("trim" in f for f in r["flags"])


def test_missing_and_not_a_video(tmp_path):
    with pytest.raises(InputError, match="not found"):
        evaluate(tmp_path / "nope.mp4")
    bad = tmp_path / "x.mp4"
    bad.write_text("not a video\n" * 20)
    with pytest.raises(InputError):
        evaluate(bad)


def test_bad_options(small):
    with pytest.raises(OptionError):
        evaluate(small["stab"], max_frames=1)
    with pytest.raises(OptionError):
        evaluate(small["stab"], segment=0)


def _textured(h=144, w=256, seed=0):
    rng = np.random.default_rng(seed)
    base = rng.integers(40, 215, (h // 8, w // 8, 3)).astype(np.uint8)
    return cv2.resize(base, (w, h), interpolation=cv2.INTER_CUBIC)


def test_steady_clip_registers_reliably(tmp_path):
    """Already-registered frames are correct registrations, not failures."""
    pic = _textured()
    rng = np.random.default_rng(1)
    frames = [np.clip(pic.astype(int) + rng.integers(-2, 3, pic.shape), 0, 255).astype(np.uint8)
              for _ in range(12)]
    still = write_video(tmp_path / "still.mp4", frames)
    reg = evaluate(still, bundled=False)["video"]["registration"]
    assert reg["reliability"] == 1.0
    assert reg["already_registered"] >= 9


def test_a_black_border_does_not_change_the_image_measures(tmp_path):
    pic = _textured(seed=2)
    plain, framed = [], []
    for k in range(8):
        f = np.roll(pic, 2 * k, axis=1)
        g = np.zeros((176, 304, 3), np.uint8)
        g[16:160, 24:280] = f
        plain.append(np.ascontiguousarray(g[16:160, 24:280]))
        framed.append(g)
    lossless = {"qp": "0"}   # the same picture in both files, to the pixel
    a = evaluate(write_video(tmp_path / "a.mp4", plain, options=lossless), bundled=False)["video"]
    b = evaluate(write_video(tmp_path / "b.mp4", framed, options=lossless), bundled=False)["video"]
    assert b["black_border_mean"] == pytest.approx(1 - 144 * 256 / (176 * 304), abs=0.01)
    assert a["black_border_mean"] < 0.005
    assert b["sharpness_mean"] == pytest.approx(a["sharpness_mean"], rel=0.01)
    assert b["edge_density_mean"] == pytest.approx(a["edge_density_mean"], rel=0.01)
    assert b["itf_db"] == pytest.approx(a["itf_db"], abs=0.05)
    assert b["interframe"]["ssim_mean"] == pytest.approx(a["interframe"]["ssim_mean"], abs=1e-3)


def test_memory_does_not_grow_with_the_clip(tmp_path):
    """Peak memory is a window of frames, not frames x clip length."""
    import tracemalloc

    def clip(n):
        return make_clip(tmp_path / f"m{n}", size=(320, 180), n_frames=n, path="pan",
                         jitter="vibration", intensity="medium", seed=4)

    short, long = clip(12), clip(36)
    evaluate(short["shaky"], short["ideal"], bundled=False)       # imports, caches
    peaks = []
    for c in (short, long):
        tracemalloc.start()
        evaluate(c["shaky"], c["ideal"], bundled=False)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    frame = 320 * 180 * 3
    assert peaks[1] < 1.25 * peaks[0] + 2 * frame, peaks   # 3x the frames, not 3x the memory
