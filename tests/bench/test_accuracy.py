"""bench accuracy: seed 001's protocol, sign convention, density classes, JSON records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from steadyframe.bench import accuracy as A
from steadyframe.cli import main
from steadyframe.config import ChannelConfig
from steadyframe.types import OptionError

SMALL = (320, 240)


@pytest.fixture(scope="module")
def small_image():
    return A.load_bench_image("astronaut", SMALL)


def test_protocol_values_are_seed_001s():
    assert A.TX == (2.5, 5.0, -7.5, 10.0, -12.5, 70.0, -50.0)
    assert A.TY == (1.5, 3.0, 5.0, 10.0, -12.0, 50.0, -70.0)
    assert A.THETA == (2.5, -5.0, 7.5, -10.0, 12.5, -15.0, 45.0)
    paired = A.transforms("paired")
    assert [(t.tx, t.ty) for t in paired if t.experiment == "translation"] == list(zip(A.TX, A.TY))
    assert [t.theta for t in paired if t.experiment == "rotation"] == list(A.THETA)
    assert len(A.transforms("separate")) == 21
    with pytest.raises(OptionError):
        A.transforms("diagonal")


def test_matrix_convention_round_trips():
    M = A.rigid_matrix(5.0, -3.0, 7.5, (640, 480))
    assert np.allclose(A.decompose(M, (640, 480)), (5.0, -3.0, 7.5))
    c = np.array([319.5, 239.5, 1.0])
    assert np.allclose((M @ c)[:2], c[:2] + [5.0, -3.0])   # the centre moves by (tx, ty)


def test_positive_tx_moves_content_right(small_image):
    a, b = A.make_pair(small_image, A.Transform("tx", 1, 5.0, 0.0, 0.0))
    # b(x) = a(x - 5): column 100 of a is column 105 of b
    assert np.abs(b[20:-20, 105].astype(int) - a[20:-20, 100].astype(int)).max() <= 1


@pytest.mark.parametrize("tf", [A.Transform("tx", 2, 5.0, 0.0, 0.0), A.Transform("rotation", 3, 0.0, 0.0, 7.5)])
def test_orb_recovers_known_motion(small_image, tf):
    a, b = A.make_pair(small_image, tf)
    e = A.estimate(a, b, "orb")
    assert e["ok"], e
    assert abs(e["est_tx"] - tf.tx) < 0.1 and abs(e["est_ty"] - tf.ty) < 0.1
    assert abs(e["est_theta"] - tf.theta) < 0.05
    if tf.tx:
        assert e["est_tx"] > 0   # same sign as the ground truth, no flips


def test_density_classes_of_known_images():
    assert A.density_class(501) == "high" and A.density_class(500) == "medium"
    assert A.density_class(200) == "medium" and A.density_class(199) == "low"
    got = {i.name: i.density_class for i in A.default_images()}
    assert got == {"astronaut": "high", "camera": "high", "brick": "medium", "coffee~blur1": "medium",
                   "moon": "low", "astronaut~blur3~contrast0.5": "low"}


def test_records_have_the_keys_and_summary(small_image):
    res = A.run_accuracy([small_image], ["orb"], runs=1)
    keys = {"channel", "image", "density_class", "gt_tx", "gt_ty", "gt_theta", "est_tx", "est_ty",
            "est_theta", "ok"}
    assert len(res["records"]) == 14
    for r in res["records"]:
        assert keys <= set(r)
    s = res["summary"]["by_class"][small_image.density_class]["orb"]
    assert s["failures"] == 0 and s["tx"]["mean"] < 0.1 and s["theta"]["mean"] < 0.1
    text = A.format_report(res)
    assert "study" in text and "GT Tx" in text


def test_cli_json_is_one_document(tmp_path, capsys):
    import cv2

    img = A.load_bench_image("camera", SMALL).first
    cv2.imwrite(str(tmp_path / "mine.png"), img)
    rc = main(["bench", "accuracy", "--images", str(tmp_path), "--channel", "sift", "--runs", "1",
               "--size", "320x240", "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert {r["image"] for r in doc["records"]} == {"mine.png"}
    assert "summary" in doc and doc["images"][0]["density_class"] in ("high", "medium", "low")


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["bench", "accuracy", "--images", str(tmp_path / "nope"), "--json"]) == 1
    assert main(["bench", "accuracy", "--runs", "0", "--channel", "orb"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("steadyframe: error:") for e in err)


@pytest.mark.parametrize("bad", [dict(border=-1), dict(border=2.5), dict(top_k=-3), dict(nms="gauss"),
                                 dict(nms_radius=0), dict(nms_threshold=1.5), dict(top_k=True)])
def test_new_channel_options_validate(bad):
    with pytest.raises(OptionError):
        ChannelConfig(**bad)
