"""The framing benchmark's measurements on clips whose answer is known.

A small synthetic clip (a textured photo, no dark scenery, so the border
detector has nothing to mistake for fill) is stabilized with ``border=black``
(the correction uncovers part of every frame: border shows) and
``border=crop`` (one zoom > 1 that keeps every border out); the benchmark's
measurements of the output videos must say so, and its similarity fit of the
outputs must find the zoom and coverage the runs' own corrections give.
vid.stab's part runs only where FFmpeg with libvidstab is installed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

try:
    from benchmarks import _common as C
    from benchmarks import _peers, framing as F
except ImportError:  # run as `pytest` from elsewhere: the benchmarks live beside the tests
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks import _common as C
    from benchmarks import _peers, framing as F

from steadyframe.bench import SynthSpec
from steadyframe.types import OptionError

SIZE = (320, 180)


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> dict:
    spec = SynthSpec(photo="brick", size=SIZE, n_frames=30, path="static", jitter="handheld",
                     intensity="medium", seed=3)
    p = C.synth_clip(spec, cache=tmp_path_factory.mktemp("synth"))
    return {**p, "shake": F.truth_jitter(p["truth"])}


@pytest.fixture(scope="module")
def runs(clip, tmp_path_factory) -> dict:
    out = {}
    folder = tmp_path_factory.mktemp("framing")
    for border in ("black", "crop"):
        dst = folder / f"{border}.mp4"
        run = F.run_steadyframe(clip["shaky"], dst, {"border": border})
        out[border] = {"run": run, "measure": F.measure_output(dst, clip["shaky"]), "plan": F.plan_figures(run)}
    return out


def test_input_shows_no_border(clip):
    m = F.measure_output(clip["shaky"], clip["shaky"], fit=False)
    assert m["frames"] == 30
    assert m["border_frames"] == 0.0
    assert m["sharpness_ratio"] == pytest.approx(1.0)
    assert "fit_scale" not in m


def test_black_border_run_shows_border(runs):
    r = runs["black"]
    assert r["run"]["summary"]["max_zoom"] == pytest.approx(1.0)
    assert r["measure"]["border_frames"] > 0          # detected on the decoded video
    assert r["measure"]["border_mean"] > 0
    assert r["plan"]["uncovered_frames"] > 0.5        # the corrections uncover most frames
    fit = F.fit_figures(r["measure"], SIZE)
    assert r["measure"]["fit_failed"] == 0
    assert fit["scale_mean"] == pytest.approx(1.0, abs=0.005)
    assert fit["uncovered_frames"] == pytest.approx(r["plan"]["uncovered_frames"], abs=0.1)
    assert fit["uncovered_mean"] == pytest.approx(r["plan"]["uncovered_mean"], rel=0.1)


def test_crop_run_has_no_border_and_its_zoom_is_found(runs):
    r = runs["crop"]
    s = r["run"]["summary"]
    assert s["mean_zoom"] > 1.01
    assert r["measure"]["border_frames"] == 0.0
    assert r["plan"]["uncovered_frames"] == 0.0
    fit = F.fit_figures(r["measure"], SIZE)
    assert fit["uncovered_frames"] == 0.0
    assert fit["scale_mean"] == pytest.approx(s["mean_zoom"], rel=0.005)
    assert r["plan"]["scale_mean"] == pytest.approx(s["mean_zoom"], rel=0.005)
    # zooming softens the inner region more than warping alone does
    assert r["measure"]["sharpness_ratio"] < runs["black"]["measure"]["sharpness_ratio"]


def test_residual_jitter_from_corrections_and_from_fits_agree(clip, runs):
    shake = clip["shake"]
    n = len(shake)
    before = F.output_jitter(np.tile(np.eye(3), (n, 1, 1)), shake, SIZE)
    assert before > 1.0                                        # the clip is shaky
    assert F.output_jitter(np.linalg.inv(shake), shake, SIZE) == pytest.approx(0.0, abs=1e-9)
    for r in runs.values():
        exact = F.output_jitter(r["run"]["correction"], shake, SIZE)
        fitted = F.output_jitter(r["measure"]["fits"], shake, SIZE)
        assert fitted == pytest.approx(exact, rel=0.1, abs=0.05)


def test_uncovered_fractions_of_known_corrections():
    w, h = SIZE
    shift = np.array([[1.0, 0, 32], [0, 1, 0], [0, 0, 1]])           # 32 px of 320 uncovered on the left
    zoom = np.array([[1.2, 0, -0.1 * (w - 1)], [0, 1.2, -0.1 * (h - 1)], [0, 0, 1]])
    down = np.array([[1.0, 0, 0], [0, 1, 9], [0, 0, 1]])              # edges on the output's edges, 9 of 180 rows
    u = F.uncovered_fractions(np.stack([np.eye(3), shift, zoom]), SIZE)
    assert u == pytest.approx([0.0, 0.1, 0.0], abs=1e-6)
    assert F.uncovered_fractions(down[None], SIZE) == pytest.approx([0.05], abs=1e-9)
    assert F.uncovered_fractions(np.full((1, 3, 3), np.nan), SIZE) == pytest.approx([1.0])
    assert F.uncovered_share(u, SIZE) == pytest.approx((1 / 3, 0.1 / 3, 0.1))
    assert F.correction_scales(np.stack([shift, zoom])) == pytest.approx([1.0, 1.2])


def test_configuration_lists():
    assert F.parse_configs("default; border=crop;border=adaptive,max_zoom=1.3") == [
        ("default", {}), ("border=crop", {"border": "crop"}),
        ("border=adaptive,max_zoom=1.3", {"border": "adaptive", "max_zoom": 1.3})]
    with pytest.raises(OptionError):
        F.parse_configs("border=nonesuch")
    with pytest.raises(OptionError):
        F.parse_configs("border")
    assert "default" == F.default_configs().split(";")[0]
    assert F.parse_vidstab("optzoom=1;optzoom=2:crop=keep") == [
        ("vid.stab optzoom=1", "optzoom=1:crop=black"), ("vid.stab optzoom=2:crop=keep", "optzoom=2:crop=keep")]


def test_cut_clip(clip, tmp_path):
    from steadyframe.io import probe

    cut = F.cut_clip(clip["shaky"], 12, cache=tmp_path)
    assert probe(cut).frame_count == 12
    assert F.cut_clip(clip["shaky"], 100, cache=tmp_path) == Path(clip["shaky"])


@pytest.mark.skipif(not _peers.peers_available()["vidstab_ffmpeg"], reason="FFmpeg with libvidstab not installed")
def test_vidstab_zoom_and_coverage_are_measured(clip, tmp_path):
    # zoom=-10 shrinks vid.stab's picture to 1/1.1 of the frame: every frame shows a border;
    # zoom=10 enlarges it 1/0.9 times, the same for every frame (optzoom=1's choice depends on the
    # library's version and on the clip, so the test fixes the zoom and checks the measure)
    dst0, dst1 = tmp_path / "out.mp4", tmp_path / "zoomed.mp4"
    F.run_vidstab(clip["shaky"], dst0, "optzoom=0:zoom=-10:crop=black", crf=20, preset="veryfast")
    F.run_vidstab(clip["shaky"], dst1, "optzoom=0:zoom=10:crop=black", crf=20, preset="veryfast")
    m0 = F.measure_output(dst0, clip["shaky"])
    m1 = F.measure_output(dst1, clip["shaky"])
    f0, f1 = F.fit_figures(m0, SIZE), F.fit_figures(m1, SIZE)
    assert m0["fit_failed"] == 0 and m1["fit_failed"] == 0
    assert f0["scale_mean"] == pytest.approx(1 / 1.1, rel=0.005)
    assert f0["uncovered_frames"] == 1.0 and f0["uncovered_mean"] > 0.1
    assert f1["scale_mean"] == pytest.approx(1 / 0.9, rel=0.005)
    assert f1["scale_max"] == pytest.approx(f1["scale_mean"], rel=0.005)
