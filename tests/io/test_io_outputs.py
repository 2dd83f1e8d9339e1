"""check_outputs: every output of a run is checked before any work starts."""

from __future__ import annotations

import os

import pytest

from _iosynth import make_clip, pattern_frames
from steadyframe.io import check_outputs
from steadyframe.types import OptionError, OutputError


def _error(inputs, outputs, *words, **kw) -> str:
    with pytest.raises(OutputError) as ei:
        check_outputs(inputs, outputs, **kw)
    msg = str(ei.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


@pytest.fixture
def clip(tmp_path):
    return make_clip(tmp_path / "in.mp4", pattern_frames(2, 32, 24))


def test_valid_outputs_come_back_absolute(clip, tmp_path):
    got = check_outputs(clip, {"video": tmp_path / "o.mp4", "panels": tmp_path / "p.mp4",
                               "plot": tmp_path / "t.SVG", "transforms": tmp_path / "t.csv", "none": None})
    assert set(got) == {"video", "panels", "plot", "transforms"}
    assert all(p.is_absolute() for p in got.values())
    assert got["plot"] == tmp_path / "t.SVG"
    assert list(tmp_path.iterdir()) == [clip]  # checking creates nothing


@pytest.mark.parametrize("kind,name,words", [
    ("plot", "out.xyz", [".xyz", ".png"]),
    ("plot", "out", ["(none)"]),
    ("transforms", "t.txt", [".txt", ".jsonl"]),
    ("video", "o.avi", [".avi", "h264"]),
    ("panels", "p.avi", [".avi", "h264"]),
])
def test_extension_must_fit_the_kind(clip, tmp_path, kind, name, words):
    _error(clip, {kind: tmp_path / name}, name, *words)


def test_extension_follows_the_codecs(clip, tmp_path):
    check_outputs(clip, {"video": tmp_path / "o.avi", "panels": tmp_path / "p.mkv"}, codec="ffv1")
    _error(clip, {"video": tmp_path / "o.mp4"}, "ffv1", codec="ffv1")
    _error(clip, {"panels": tmp_path / "p.mp4"}, "ffv1", codec="ffv1")  # lossless panels follow ffv1
    check_outputs(clip, {"panels": tmp_path / "p.mp4"}, codec="ffv1", panels_codec="h264")
    with pytest.raises(OptionError):
        check_outputs(clip, {"video": tmp_path / "o.mp4"}, codec="divx")


def test_two_outputs_on_one_path(clip, tmp_path):
    _error(clip, {"video": tmp_path / "o.mp4", "panels": tmp_path / "o.mp4"}, "same file", "o.mp4")
    _error(clip, {"plot": tmp_path / "a.png", "video": tmp_path / "v.mp4",
                  "transforms": tmp_path / "t.csv", "panels": tmp_path / "sub" / ".." / "v.mp4"}, "same file")
    (tmp_path / "old.mp4").write_bytes(b"old")
    os.symlink(tmp_path / "old.mp4", tmp_path / "link.mp4")
    _error(clip, {"video": tmp_path / "old.mp4", "panels": tmp_path / "link.mp4"}, "same file")


def test_output_on_an_input(clip, tmp_path):
    _error(clip, {"panels": clip}, "same file as the input")
    _error(clip, {"video": tmp_path / "." / "in.mp4"}, "same file as the input")
    log = tmp_path / "t.jsonl"
    log.write_text("{}")
    _error([clip, log], {"transforms": log}, "transforms log", "input")
    link = tmp_path / "alias.mp4"
    os.symlink(clip, link)
    _error(clip, {"video": link}, "same file as the input")
    check_outputs(["http://example.invalid/x.mp4", 0, None], {"video": tmp_path / "o.mp4"})  # not files


def test_image_output_inside_an_input_image_folder(tmp_path):
    imgs = tmp_path / "frames"
    imgs.mkdir()
    _error(imgs, {"plot": imgs / "plot.png"}, "input image folder")
    _error([imgs], {"plot": tmp_path / "frames" / "." / "plot.PNG"}, "input image folder")
    check_outputs(imgs, {"plot": imgs / "plot.svg", "video": imgs / "o.mp4", "transforms": imgs / "t.csv"})
    check_outputs(imgs, {"plot": tmp_path / "plot.png"})


def test_folder_missing_directory_or_device(clip, tmp_path):
    _error(clip, {"plot": tmp_path / "no" / "p.png"}, "does not exist", "plot")
    (tmp_path / "d.png").mkdir()
    _error(clip, {"plot": tmp_path / "d.png"}, "is a directory")
    _error(clip, {"transforms": "/dev/null"}, "not a regular file")
    (tmp_path / "f").write_text("x")
    _error(clip, {"plot": tmp_path / "f" / "p.png"}, "not a directory")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_folder(clip, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        _error(clip, {"transforms": ro / "t.jsonl"}, "not writable")
    finally:
        ro.chmod(0o700)


def test_unknown_kind_is_a_programming_error(clip, tmp_path):
    with pytest.raises(ValueError, match="unknown output kind"):
        check_outputs(clip, {"movie": tmp_path / "o.mp4"})


# ------------------------------------------------------------- atomic_path


def test_atomic_path_replaces_on_success_only(tmp_path):
    from steadyframe.io import atomic_path

    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target, "plot") as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".png" and tmp.name.startswith(".fig.")
            tmp.write_bytes(b"half")
            raise RuntimeError("renderer crashed")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]
    with atomic_path(target, "plot") as tmp:
        tmp.unlink()  # a library that replaces the file instead of writing into it
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_atomic_path_mode_follows_the_umask(tmp_path):
    from steadyframe.io import atomic_path

    old = os.umask(0o027)
    try:
        with atomic_path(tmp_path / "a.svg") as tmp:
            tmp.write_text("<svg/>")
    finally:
        os.umask(old)
    assert (tmp_path / "a.svg").stat().st_mode & 0o777 == 0o640


def test_atomic_path_does_not_follow_a_planted_link(tmp_path):
    """A link planted where a temporary name could be guessed is never written through."""
    from steadyframe.io import atomic_path

    victim = tmp_path / "victim"
    victim.write_bytes(b"keep")
    for name in (".r.part.html", "r.html.tmp", ".r.html.tmp"):
        os.symlink(victim, tmp_path / name)
    with atomic_path(tmp_path / "r.html", "report") as tmp:
        tmp.write_text("<html></html>")
    assert victim.read_bytes() == b"keep"
    assert (tmp_path / "r.html").read_text() == "<html></html>" and not (tmp_path / "r.html").is_symlink()


def test_atomic_path_errors_are_one_line(tmp_path):
    from steadyframe.io import atomic_path

    with pytest.raises(OutputError) as ei:
        with atomic_path(tmp_path / "missing" / "x.png", "plot"):
            pass
    assert "plot" in str(ei.value) and "\n" not in str(ei.value)
    with pytest.raises(OutputError, match="nothing was written"):
        with atomic_path(tmp_path / "x.png", "plot") as tmp:
            tmp.unlink()
    assert list(tmp_path.iterdir()) == []


def test_video_sink_mode_follows_the_umask(tmp_path):
    from steadyframe.io import write_frames

    old = os.umask(0o002)
    try:
        write_frames(tmp_path / "o.mkv", pattern_frames(2, 32, 24), 30, codec="ffv1")
    finally:
        os.umask(old)
    assert (tmp_path / "o.mkv").stat().st_mode & 0o777 == 0o664  # not mkstemp's 0600
    (tmp_path / "o.mkv").chmod(0o640)
    write_frames(tmp_path / "o.mkv", pattern_frames(3, 32, 24), 30, codec="ffv1")  # replacing keeps the mode
    assert (tmp_path / "o.mkv").stat().st_mode & 0o777 == 0o640


def test_video_sink_temporary_that_cannot_be_created_is_one_output_error(tmp_path, monkeypatch):
    import errno
    import tempfile

    from steadyframe.io import VideoSink

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tempfile, "mkstemp", full)
    with pytest.raises(OutputError) as ei:
        VideoSink(tmp_path / "o.mp4", width=32, height=24, fps=30)
    assert "No space left" in str(ei.value) and "\n" not in str(ei.value)
    assert list(tmp_path.iterdir()) == []


def test_ensure_folder_can_check_without_creating(tmp_path):
    from steadyframe.io import ensure_folder

    target = tmp_path / "a" / "b"
    assert ensure_folder(target, "report folder", create=False) == target
    assert not (tmp_path / "a").exists()  # checking created nothing
    (tmp_path / "f").write_text("x")
    for bad in (tmp_path / "f", tmp_path / "f" / "sub"):
        with pytest.raises(OutputError) as ei:
            ensure_folder(bad, "report folder", create=False)
        assert "report folder" in str(ei.value) and "file" in str(ei.value)
    assert ensure_folder(target, "report folder").is_dir()
    assert ensure_folder(target, "report folder", create=False) == target
