"""Low-feature photographs for bench accuracy; the auto channel solves them; the published protocol."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from steadyframe.bench import accuracy as A
from steadyframe.bench.lowtexture import SCENES, frames_from_clip, write_low_texture_set
from steadyframe.cli import main

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
SIZE = (400, 300)


@pytest.fixture(scope="module")
def low_set(tmp_path_factory):
    d = tmp_path_factory.mktemp("lowtex")
    write_low_texture_set(d)
    return d


def test_synthetic_scenes_are_low_feature(low_set):
    imgs = A.images_from_dir(low_set, SIZE, A.transforms())
    assert sorted(i.name for i in imgs) == sorted(f"{n}.png" for n in SCENES)
    assert all(i.density_class == "low" for i in imgs)
    dark = next(i for i in imgs if i.name == "dark_scene.png")
    assert cv2.cvtColor(dark.first, cv2.COLOR_BGR2GRAY).mean() < 25


def _check_auto_solves(images):
    res = A.run_accuracy(images, ["auto"], runs=1)
    recs = res["records"]
    assert len(recs) == 14 * len(images)
    bad = [(r["image"], r["experiment"], r["sample"], r.get("reason", r["status"])) for r in recs if not r["ok"]]
    assert not bad
    tr = [r for r in recs if r["experiment"] == "translation"]
    assert np.mean([r["err_tx"] for r in tr]) <= 0.1 and np.mean([r["err_ty"] for r in tr]) <= 0.1
    rot45 = [r for r in recs if r["gt_theta"] == 45.0]
    assert max(r["err_theta"] for r in rot45) < 0.1
    return res


def test_auto_solves_every_case_on_low_feature_scenes(low_set):
    res = _check_auto_solves(A.images_from_dir(low_set, SIZE, A.transforms()))
    assert "direct" in {r["channel_used"] for r in res["records"]}
    assert "cases solved" in A.format_report(res)


@pytest.mark.skipif(not REAL.is_dir(), reason="shared real clips not available")
def test_auto_solves_low_texture_frames_cut_from_real_clips(tmp_path):
    clips = [REAL / "lowtexture_white_walls_handheld_1080x1920.mp4", REAL / "lowlight_dusk_walk_path_848x480.mp4"]
    clips = [c for c in clips if c.is_file()]
    if not clips:
        pytest.skip("low-texture clips not available")
    for c in clips:
        for k, f in enumerate(frames_from_clip(c, 1, candidates=4)):
            cv2.imwrite(str(tmp_path / f"{c.stem}_{k}.png"), f)
    _check_auto_solves(A.images_from_dir(tmp_path, SIZE, A.transforms()))


def test_published_protocol_keeps_100_matches_without_refinement():
    cfg = A._config("orb", "rigid2pt", 0, "flann", 0.7, "published")
    assert cfg.channel.top_n == A.PUBLISHED_TOP_N == 100
    assert A._config("orb", "rigid2pt", 0, "flann", 0.7).channel.top_n == 0
    from steadyframe.analysis import MotionAnalyzer

    an = MotionAnalyzer(cfg, 64, 48)
    A._without_refinement(an.channel)
    assert an.channel.refine_window == 0
    assert type(an.channel).refine_window > 0          # the class default is untouched


def test_published_protocol_averages_wrong_fits_the_improved_one_fails_them(monkeypatch):
    img = A.load_bench_image("astronaut", (160, 120))

    def wrong(first, second, channel, **kw):           # every fit 20 px off in x
        return {"ok": True, "status": "ok", "n_keypoints": 50, "n_matches": 50, "n_inliers": 50,
                "channel_used": channel, "est_tx": 20.0, "est_ty": 0.0, "est_theta": 0.0}

    monkeypatch.setattr(A, "estimate", wrong)
    pub = A.run_accuracy([img], ["orb"], runs=1, protocol="published")
    imp = A.run_accuracy([img], ["orb"], runs=1)
    tr = [r for r in pub["records"] if r["experiment"] == "translation"]
    assert all(r["ok"] and r["gross"] for r in tr)
    expect = np.mean([abs(20.0 - t) for t in A.TX])
    assert pub["summary"]["by_class"][img.density_class]["orb"]["tx"]["mean"] == pytest.approx(expect)
    assert imp["summary"]["by_class"][img.density_class]["orb"]["tx"]["mean"] is None
    assert all(not r["ok"] and r["status"] == "wrong" for r in imp["records"] if r["experiment"] == "translation")
    with pytest.raises(A.OptionError):
        A.run_accuracy([img], ["orb"], runs=1, protocol="as-i-like")


def test_cli_runs_the_published_protocol(low_set, capsys):
    rc = main(["bench", "accuracy", "--images", str(low_set), "--channel", "klt", "--runs", "1",
               "--size", "160x120", "--protocol", "published", "--json", "-q"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["protocol"] == "published"
    assert {r["channel_used"] for r in out["records"] if r["ok"]} <= {"klt"}


def test_cli_writes_the_scene_set(tmp_path, capsys):
    assert main(["bench", "scenes", str(tmp_path / "set")]) == 0
    written = capsys.readouterr().out.split()
    assert sorted(Path(p).name for p in written) == sorted(f"{n}.png" for n in SCENES)
    assert all(cv2.imread(p) is not None for p in written)
