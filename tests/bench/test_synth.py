import json
import types

import cv2
import numpy as np
import pytest

from steadyframe.bench.photos import PHOTOS, load_photo
from steadyframe.bench.synth import (
    INTENSITY_CLASSES,
    INTENSITY_MAX_ROLL_DEG,
    JITTERS,
    INTENSITIES,
    PATHS,
    SynthSpec,
    centre_displacement,
    synthesize,
    write_clip,
)
from steadyframe.types import InputError, OptionError

SMALL = (320, 180)


def _grid(size):
    w, h = size
    xs, ys = np.meshgrid(np.linspace(0.2, 0.8, 4) * w, np.linspace(0.2, 0.8, 4) * h)
    return np.stack([xs.ravel(), ys.ravel()], 1)


def _apply(M, p):
    q = np.c_[p, np.ones(len(p))] @ M.T
    return q[:, :2] / q[:, 2:]


# ----------------------------------------------------------------- photos

def test_photos_load_offline_as_bgr():
    assert "astronaut" in PHOTOS and "horse" not in PHOTOS
    for name in PHOTOS:
        img = load_photo(name)
        assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3, name
        assert min(img.shape[:2]) >= 100, name


def test_load_photo_user_path_and_missing(tmp_path):
    ref = load_photo("coffee")
    p = tmp_path / "x.png"
    cv2.imwrite(str(p), ref)
    assert np.array_equal(load_photo(p), ref)
    with pytest.raises(InputError):
        load_photo(tmp_path / "missing.png")
    with pytest.raises(InputError):
        load_photo("not_a_photo_name")


# ----------------------------------------------------------------- spec

@pytest.mark.parametrize("kw", [
    dict(size=(4, 4)), dict(size=(640,)), dict(n_frames=1), dict(n_frames=2.5), dict(fps=0),
    dict(fps=float("nan")), dict(path="dolly"), dict(jitter="earthquake"), dict(intensity="extreme"),
    dict(noise=-1), dict(noise=1000), dict(blur=-0.1), dict(blur=50), dict(seed=-3),
])
def test_spec_rejects_absurd_values(kw):
    with pytest.raises(OptionError):
        SynthSpec(**kw)


def test_spec_missing_photo_is_input_error():
    with pytest.raises(InputError):
        synthesize(SynthSpec(photo="/nonexistent/photo.png", n_frames=3, size=SMALL))


# ----------------------------------------------------------------- truth

@pytest.mark.parametrize("jitter", JITTERS)
@pytest.mark.parametrize("intensity", INTENSITIES)
def test_intensity_classes(jitter, intensity):
    clip = synthesize(SynthSpec(size=SMALL, n_frames=90, jitter=jitter, intensity=intensity, seed=0))
    w, h = SMALL
    c = np.array([[(w - 1) / 2, (h - 1) / 2]])
    steps = np.array([np.hypot(*(_apply(m, c)[0] - c[0])) for m in clip.motions()])
    lo, hi = INTENSITY_CLASSES[intensity]
    assert lo <= steps.mean() < hi
    assert np.isclose(centre_displacement(clip.jitter, SMALL).mean(), steps.mean())
    st = clip.stats()
    assert 0 < st["max_roll_deg"] <= INTENSITY_MAX_ROLL_DEG[intensity] + 1e-9


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("jitter", ["handheld", "impacts"])
def test_no_border_in_any_frame(path, jitter):
    clip = synthesize(SynthSpec(size=SMALL, n_frames=120, path=path, jitter=jitter, intensity="high",
                                seed=3))
    ones = np.full(clip.reference.shape[:2], 255, np.uint8)
    for P in (clip.shaky_path, clip.ideal_path):
        for M in P:
            cover = clip._warp(ones, M, border_value=0)
            assert cover.min() == 255


def test_paths_and_jitter_compose():
    clip = synthesize(SynthSpec(size=SMALL, n_frames=20, path="rotate", jitter="vibration"))
    assert clip.ideal_path.shape == clip.jitter.shape == clip.shaky_path.shape == (20, 3, 3)
    assert np.allclose(clip.shaky_path, clip.jitter @ clip.ideal_path)
    mo = clip.motions()
    assert mo.shape == (19, 3, 3)
    assert np.allclose(mo[4] @ clip.shaky_path[4], clip.shaky_path[5])
    # shaky frame == ideal frame warped by the jitter (interior; double interpolation)
    for i in (0, 7, 19):
        warped = cv2.warpAffine(clip.render_ideal(i), clip.jitter[i][:2], SMALL, flags=cv2.INTER_LINEAR)
        diff = np.abs(warped.astype(int) - clip.render_shaky(i).astype(int))[8:-8, 8:-8]
        assert diff.mean() < 2.5


def test_motions_match_rendering():
    clip = synthesize(SynthSpec(size=SMALL, n_frames=12, path="pan", jitter="handheld",
                                intensity="medium", seed=5))
    mo = clip.motions()
    frames = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).astype(np.float32) for f in clip.shaky_frames()]
    g = _grid(SMALL)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-7)
    for i in (0, 4, 10):
        (dx, dy), _ = cv2.phaseCorrelate(frames[i], frames[i + 1])
        # ECC warp maps template (frame i+1) coordinates into frame i
        init = np.float32([[1, 0, -dx], [0, 1, -dy]])
        _, W = cv2.findTransformECC(frames[i + 1], frames[i], init, cv2.MOTION_AFFINE, crit, None, 3)
        est = np.linalg.inv(np.vstack([W, [0, 0, 1]]))
        err = np.hypot(*(_apply(est, g) - _apply(mo[i], g)).T)
        assert err.max() < 0.1, err.max()


def test_determinism_by_seed():
    spec = SynthSpec(size=SMALL, n_frames=8, jitter="impacts", noise=3.0, blur=0.5,
                     moving_object=True, seed=11)
    a, b = synthesize(spec), synthesize(spec)
    assert np.array_equal(a.shaky_path, b.shaky_path)
    for fa, fb in zip(a.shaky_frames(), b.shaky_frames()):
        assert np.array_equal(fa, fb)
    c = synthesize(SynthSpec(size=SMALL, n_frames=8, jitter="impacts", seed=12))
    assert not np.allclose(a.jitter, c.jitter)


def test_options_change_frames():
    base = SynthSpec(size=SMALL, n_frames=6, jitter="handheld", intensity="high")
    ref = synthesize(base).render_shaky(3)
    dark = synthesize(SynthSpec(**{**base.to_dict(), "size": SMALL, "low_light": True})).render_shaky(3)
    assert dark.mean() < 0.6 * ref.mean() and dark.std() < ref.std()
    noisy = synthesize(SynthSpec(**{**base.to_dict(), "size": SMALL, "noise": 5.0})).render_shaky(3)
    assert 3.5 < (noisy.astype(float) - ref).std() < 6.5
    blurred = synthesize(SynthSpec(**{**base.to_dict(), "size": SMALL, "blur": 1.0})).render_shaky(3)
    lap = lambda f: cv2.Laplacian(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), cv2.CV_64F).var()
    assert lap(blurred) < lap(ref)
    obj = synthesize(SynthSpec(**{**base.to_dict(), "size": SMALL, "moving_object": True}))
    assert not np.array_equal(obj.render_shaky(3), ref)
    assert not np.array_equal(obj.render_ideal(3), synthesize(base).render_ideal(3))
    for f in (ref, dark, noisy, blurred):
        assert f.shape == (180, 320, 3) and f.dtype == np.uint8


def test_long_clip_is_lazy_and_frames_are_random_access():
    """A ten-minute clip holds only its reference image and per-frame matrices;
    any frame renders on its own, the same as reached by the generator."""
    n = 18000
    clip = synthesize(SynthSpec(n_frames=n, jitter="handheld", intensity="high", path="pan", noise=2.0))
    assert clip.reference.nbytes < 4 * 640 * 360 * 3 * 4
    held = sum(v.nbytes for v in vars(clip).values() if isinstance(v, np.ndarray))
    assert held < clip.reference.nbytes + 3 * n * 9 * 8 + 1024    # no frame is stored
    gen = clip.shaky_frames()
    assert isinstance(gen, types.GeneratorType)
    assert np.array_equal(next(gen), clip.render_shaky(0)) and clip.render_shaky(0).shape == (360, 640, 3)
    late = clip.render_shaky(n - 1)
    assert np.array_equal(next(clip.shaky_frames(start=n - 1)), late)
    assert np.array_equal(clip.render_shaky(n - 1), late)          # deterministic, noise included
    assert len(list(clip.shaky_frames(start=n - 1, stop=n + 5))) == 1


def test_truth_dict_and_write_clip(tmp_path):
    clip = synthesize(SynthSpec(size=(64, 48), n_frames=6, jitter="vibration", seed=2))
    d = clip.truth_dict()
    json.dumps(d)
    assert np.allclose(np.array(d["motions"]), clip.motions())
    assert d["spec"]["jitter"] == "vibration"
    paths = write_clip(clip, tmp_path / "h264")
    assert paths["shaky"].name == "shaky.mp4" and all(p.is_file() for p in paths.values())
    paths = write_clip(clip, tmp_path / "lossless", codec="ffv1")
    assert paths["shaky"].name == "shaky.mkv"
    import av
    with av.open(str(paths["ideal"])) as c:
        frames = [f.to_ndarray(format="bgr24") for f in c.decode(video=0)]
    assert len(frames) == 6
    assert all(np.array_equal(f, clip.render_ideal(i)) for i, f in enumerate(frames))
    assert json.loads(paths["truth"].read_text())["n_frames"] == 6
    with pytest.raises(OptionError):
        write_clip(clip, tmp_path / "x", codec="vp9")


def test_object_size_sets_the_moving_patch_side():
    spec = SynthSpec(size=SMALL, n_frames=4, moving_object=True, object_size=0.5)
    assert synthesize(spec).object_patch.shape[:2] == (90, 90)   # half of 180 px
    assert synthesize(SynthSpec(size=SMALL, n_frames=4, moving_object=True)).object_patch.shape[:2] == (50, 50)
    assert SynthSpec.from_dict(spec.to_dict()) == spec
    for bad in (0.01, 0.95, float("nan")):
        with pytest.raises(OptionError, match="object size"):
            SynthSpec(size=SMALL, object_size=bad)
