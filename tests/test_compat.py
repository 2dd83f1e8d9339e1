"""Other stabilizers' options (vid.stab, python vidstab) mapped onto flat settings, and their CLI flags."""

from __future__ import annotations

import json
import math

import pytest

import steadyframe.compat as compat
from steadyframe.cli import build_parser, main
from steadyframe.compat import (VIDSTAB_IGNORED, keep_border, merge_options, parse_vidstab, vidstab_options,
                                vidstab_python_options)
from steadyframe.config import build_config, option_default
from steadyframe.render import BORDERS
from steadyframe.types import OptionError

# --------------------------------------------------------------------------- vid.stab


@pytest.mark.parametrize("spec,expected", [
    ("smoothing=15", {"smoother": "gaussian", "radius": 15}),
    ("smoothing=0", {"smoother": "lock"}),
    ("smoothing=12:optalgo=avg", {"smoother": "average", "radius": 12}),
    ("smoothing=12:optalgo=gauss", {"smoother": "gaussian", "radius": 12}),
    ("optalgo=avg", {"smoother": "average"}),
    ("optzoom=1", {"border": "crop"}),
    ("optzoom=2", {"border": "adaptive"}),
    ("optzoom=0:crop=black", {"border": "black"}),
    ("zoom=5", {"extra_zoom": 5.0}),
    ("zoom=-20", {"extra_zoom": -20.0}),
    ("zoom=0", {}),
    ("maxshift=40", {"max_shift": 40.0}),
    ("maxshift=-1", {"max_shift": 100_000.0}),
    ("maxangle=0.1", {"max_angle": math.degrees(0.1)}),
    ("maxangle=-1", {"max_angle": 90.0}),
    ("maxangle=3", {"max_angle": 90.0}),
    ("interpol=no", {"interpolation": "nearest"}),
    ("interpol=linear", {"interpolation": "linear"}),
    ("interpol=bilinear", {"interpolation": "linear"}),
    ("interpol=bicubic", {"interpolation": "cubic"}),
    ("accuracy=15", {"max_keypoints": option_default("max_keypoints")}),
    ("accuracy=9", {"max_keypoints": round(option_default("max_keypoints") * 9 / 15)}),
    ("tripod=1", {"smoother": "lock", "border": "crop", "reference": 0}),
    ("tripod=1:smoothing=30", {"smoother": "lock", "border": "crop", "reference": 0}),  # tripod overrides smoothing
    ("tripod=1:relative=0", {"smoother": "lock", "border": "crop", "reference": 0}),
    ("tripod=0:smoothing=8", {"smoother": "gaussian", "radius": 8}),
    ("tripod=1:optzoom=0:crop=black", {"smoother": "lock", "border": "black", "reference": 0}),
    ("relative=1:invert=0", {}),
    ("crop=black", {}),  # vid.stab's default optzoom=1 zooms the border away: nothing to fill
])
def test_vidstab_option_maps_to_known_settings(spec, expected):
    assert vidstab_options(spec) == expected


def test_keep_is_the_fill_border_when_registered(monkeypatch):
    assert keep_border() == ("fill" if "fill" in BORDERS.names() else "replicate")
    monkeypatch.setattr(compat, "_registered", lambda kind, name: False)
    assert vidstab_options("optzoom=0:crop=keep") == {"border": "replicate"}
    assert vidstab_options("optzoom=0") == {"border": "replicate"}  # vid.stab's default crop is keep
    monkeypatch.setattr(compat, "_registered", lambda kind, name: True)
    assert vidstab_options("optzoom=0:crop=keep") == {"border": "fill"}


def test_tripod_at_a_later_frame(monkeypatch):
    monkeypatch.setattr(compat, "_flat_option", lambda name: name == "reference")
    assert vidstab_options("tripod=25") == {"smoother": "lock", "border": "crop", "reference": 24}
    monkeypatch.setattr(compat, "_flat_option", lambda name: False)
    with pytest.raises(OptionError, match="tripod=25"):
        vidstab_options("tripod=25")
    assert vidstab_options("tripod=1") == {"smoother": "lock", "border": "crop"}


@pytest.mark.parametrize("spec", ["shakiness=8", "stepsize=12", "mincontrast=0.3", "show=2", "result=t.trf",
                                  "input=transforms.trf", "fileformat=2", "debug=1", "zoomspeed=1.5"])
def test_detection_and_file_options_are_accepted_and_change_nothing(spec):
    assert vidstab_options(spec) == {}


@pytest.mark.parametrize("spec,named", [
    ("shakiness=11", "shakiness"), ("shakiness=2.5", "shakiness"), ("accuracy=0", "accuracy"),
    ("mincontrast=2", "mincontrast"), ("smoothing=-3", "smoothing"), ("smoothing=ten", "smoothing"),
    ("optzoom=3", "optzoom"), ("crop=white:optzoom=0", "crop"), ("interpol=sinc", "interpol"),
    ("zoom=-80", "zoom"), ("maxshift=0", "maxshift"), ("maxshift=1", "maxshift"), ("maxangle=0", "maxangle"),
    ("invert=1", "invert"), ("relative=0", "relative"), ("optalgo=l2", "optalgo"), ("zoomspeed=9", "zoomspeed"),
    ("tripod=-1", "tripod"),
])
def test_bad_or_unsupported_values_are_one_line_errors_naming_the_option(spec, named):
    with pytest.raises(OptionError) as e:
        vidstab_options(spec)
    assert named in str(e.value) and "\n" not in str(e.value)


def test_unknown_options_are_named():
    with pytest.raises(OptionError, match="unknown vid.stab options bogus, wobble") as e:
        vidstab_options("smoothing=5:wobble=2:bogus=1")
    assert "\n" not in str(e.value)
    with pytest.raises(OptionError, match="not key=value"):
        vidstab_options("smoothing")


def test_ffmpeg_filter_syntax_and_mappings():
    assert parse_vidstab("vidstabdetect=shakiness=8:accuracy=12,vidstabtransform=smoothing='20':zoom=3") == \
        {"shakiness": "8", "accuracy": "12", "smoothing": "20", "zoom": "3"}
    assert parse_vidstab("smoothing=4:smoothing=9") == {"smoothing": "9"}  # the last one counts
    # the detect filter's tripod is the reference frame, the transform filter's a switch
    assert parse_vidstab("vidstabdetect=tripod=25,vidstabtransform=tripod=1") == {"tripod": "25"}
    assert parse_vidstab("vidstabdetect=tripod=25,vidstabtransform=tripod=0") == {"tripod": "0"}
    assert parse_vidstab("vidstabtransform=tripod=1") == {"tripod": "1"}
    from_string = vidstab_options("smoothing=15:optzoom=2:interpol=bicubic")
    assert vidstab_options({"Smoothing": 15, "optzoom": 2, "interpol": "bicubic"}) == from_string
    with pytest.raises(OptionError):
        vidstab_options(15)


def test_the_result_builds_the_config_it_says():
    cfg = build_config(**vidstab_options("shakiness=8:smoothing=15:optzoom=2:zoom=4:maxangle=0.05:interpol=no"))
    assert (cfg.smooth.method, cfg.smooth.radius, cfg.render.border) == ("gaussian", 15, "adaptive")
    assert cfg.render.extra_zoom == 4.0 and cfg.render.interpolation == "nearest"
    assert cfg.smooth.max_angle == pytest.approx(math.degrees(0.05))
    cfg = build_config(**vidstab_options("maxshift=30:accuracy=6"))
    assert cfg.smooth.max_shift == 30.0 and cfg.channel.max_keypoints == 400


def test_every_documented_ignored_option_is_range_checked_or_free_text():
    for key in VIDSTAB_IGNORED:
        assert vidstab_options({key: {"mincontrast": 0.5}.get(key, 1)}) == {}


# --------------------------------------------------------------------------- python vidstab


def test_python_vidstab_arguments():
    assert vidstab_python_options(smoothing_window=30) == {"smoother": "average", "radius": 15}
    assert vidstab_python_options(smoothing_window=1) == {"smoother": "average", "radius": 0}
    for b in ("black", "reflect", "replicate"):
        assert vidstab_python_options(border_type=b) == {"border": b}
    assert vidstab_python_options(border_size=0) == {}
    # 20 px of padding on each side of a 640 px frame: the picture fills 640/680 of the width
    z = vidstab_python_options(border_size=20, frame_size=(640, 360))["extra_zoom"]
    assert 1 + z / 100 == pytest.approx(640 / 680)
    z = vidstab_python_options(border_size=-40, frame_size=(640, 360))["extra_zoom"]
    assert 1 + z / 100 == pytest.approx(640 / 560)
    assert vidstab_python_options(kp_method="GFTT") == {"channel": "klt"}
    assert vidstab_python_options(kp_method="orb") == {"channel": "orb"}
    assert vidstab_python_options(kp_method="SIFT") == {"channel": "sift"}
    assert vidstab_python_options(processing_max_dim=500, output_fourcc="MJPG", show_progress=False) == \
        {"analysis_width": 500, "codec": "mjpeg"}
    cfg = build_config(**vidstab_python_options(30, "black", kp_method="ORB"))
    assert (cfg.smooth.method, cfg.smooth.radius, cfg.render.border, cfg.channel.name) == \
        ("average", 15, "black", "orb")


@pytest.mark.parametrize("kwargs,named", [
    ({"border_type": "wrap"}, "border_type"), ({"border_size": "auto"}, "border_size"),
    ({"border_size": 10}, "border_size"), ({"border_size": -400, "frame_size": (640, 360)}, "border_size"),
    ({"border_size": 1000, "frame_size": (640, 360)}, "border_size"), ({"kp_method": "MSER"}, "kp_method"),
    ({"smoothing_window": 0}, "smoothing_window"), ({"max_frames": 100}, "max_frames"),
    ({"layer_func": print}, "layer_func"), ({"output_fourcc": "XVID"}, "output_fourcc"),
])
def test_python_vidstab_errors_name_the_argument(kwargs, named):
    with pytest.raises(OptionError) as e:
        vidstab_python_options(**kwargs)
    assert named in str(e.value) and "\n" not in str(e.value)


# --------------------------------------------------------------------------- command line


def _cli_config(*argv):
    from steadyframe._cli_options import pipeline_options

    args = build_parser().parse_args(["stabilize", "in.mp4", "out.mp4", *argv])
    return build_config(args.preset, **pipeline_options(args))


def test_cli_vidstab_flag_builds_the_config():
    cfg = _cli_config("--vidstab", "shakiness=8:smoothing=15:optzoom=2:interpol=bicubic")
    assert (cfg.smooth.method, cfg.smooth.radius, cfg.render.border, cfg.render.interpolation) == \
        ("gaussian", 15, "adaptive", "cubic")
    cfg = _cli_config("--vidstab-python", "smoothing_window=30,border_type=black,kp_method=ORB")
    assert (cfg.smooth.method, cfg.smooth.radius, cfg.render.border, cfg.channel.name) == \
        ("average", 15, "black", "orb")


def test_explicit_flags_override_the_compat_string():
    cfg = _cli_config("--vidstab", "smoothing=15:optzoom=0:crop=black", "--radius", "7", "--border", "reflect")
    assert (cfg.smooth.method, cfg.smooth.radius, cfg.render.border) == ("gaussian", 7, "reflect")
    cfg = _cli_config("--vidstab", "smoothing=15", "--vidstab-python", "smoothing_window=8", "--smoother", "median")
    assert (cfg.smooth.method, cfg.smooth.radius) == ("median", 4)  # python vidstab comes after vid.stab
    assert merge_options({"radius": None, "border": "black"}, {"radius": 3, "border": "crop"}) == \
        {"radius": 3, "border": "black"}


def test_cli_border_size_reads_the_frame_size(shaky_clip):
    from steadyframe._cli_options import pipeline_options

    w = shaky_clip["clip"].size[0]
    args = build_parser().parse_args(["stabilize", str(shaky_clip["shaky"]), "o.mp4",
                                      "--vidstab-python", "border_size=24"])
    z = pipeline_options(args)["extra_zoom"]
    assert 1 + z / 100 == pytest.approx(w / (w + 48))


@pytest.mark.parametrize("flag,spec", [("--vidstab", "bogus=1"), ("--vidstab", "smoothing"),
                                       ("--vidstab", "maxangle=0"), ("--vidstab-python", "border_type=wrap"),
                                       ("--vidstab-python", "border_size=8")])
def test_cli_bad_compat_options_exit_2_with_one_line(tmp_path, capsys, flag, spec):
    assert main(["stabilize", str(tmp_path / "missing.mp4"), str(tmp_path / "o.mp4"), flag, spec, "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("steadyframe: error:") and "\n" not in err


def test_cli_end_to_end_optzoom_0_keeps_the_frame_unzoomed(shaky_clip, tmp_path, capsys):
    out = tmp_path / "o.mp4"
    assert main(["stabilize", str(shaky_clip["shaky"]), str(out), "--vidstab", "smoothing=10:optzoom=0:crop=black",
                 "--json", "-q"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["max_zoom"] == pytest.approx(1.0)
    assert main(["stabilize", str(shaky_clip["shaky"]), str(tmp_path / "z.mp4"), "--vidstab",
                 "smoothing=10:optzoom=1", "--json", "-q"]) == 0
    assert json.loads(capsys.readouterr().out)["max_zoom"] > 1.0  # the shake needs a zoom to hide the border
