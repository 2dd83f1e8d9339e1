"""Optional: the real clips of ../shared/data/real (skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from steadyframe.io import open_source, probe

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real"
CLIPS = sorted(REAL.glob("*.mp4")) if REAL.is_dir() else []

pytestmark = pytest.mark.skipif(not CLIPS, reason=f"no real clips in {REAL}")


@pytest.mark.parametrize("clip", CLIPS, ids=[c.name for c in CLIPS])
def test_real_clip_first_frames(clip):
    with open_source(clip) as src:
        frames = []
        for f in src:
            frames.append(f)
            if len(frames) == 5:
                break
        assert src.decode_errors == []
    assert [f.index for f in frames] == list(range(5))
    assert all(f.image.shape == (src.height, src.width, 3) for f in frames)
    assert all(b.time > a.time for a, b in zip(frames, frames[1:]))
    # the file name states the displayed size
    w, h = clip.stem.rsplit("_", 1)[1].split("x")
    assert (src.width, src.height) == (int(w), int(h))


def test_real_hevc_portrait():
    clip = REAL / "lowtexture_white_walls_handheld_1080x1920.mp4"
    if not clip.exists():
        pytest.skip("portrait clip absent")
    info = probe(clip)
    assert info.codec == "hevc" and info.rotation == 270 and info.has_audio
    assert (info.width, info.height) == (1080, 1920)
    with open_source(clip) as src:
        first = next(iter(src))
    assert first.image.shape == (1920, 1080, 3)
