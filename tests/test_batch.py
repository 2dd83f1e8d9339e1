"""steadyframe batch: inputs and output names, the manifest, resume, failure
isolation and the report, on a local two-worker Dask cluster on loopback."""

from __future__ import annotations

import csv
import json
import os
import shutil
import sqlite3
from pathlib import Path

import av
import pytest

import steadyframe
from steadyframe.batch import MANIFEST_NAME, collect_inputs, fingerprint, run_batch, settings_hash, write_report
from steadyframe.batch.runner import SchedulerError, dask_client
from steadyframe.bench.synth import SynthSpec, synthesize, write_clip
from steadyframe.cli import main
from steadyframe.types import InputError, OutputError

N_FRAMES = 16


def _clip(folder: Path, seed: int) -> Path:
    spec = SynthSpec(size=(160, 96), n_frames=N_FRAMES, path="pan", jitter="vibration", intensity="high", seed=seed)
    return Path(write_clip(synthesize(spec), folder)["shaky"])


def _frames(path: Path) -> int:
    with av.open(str(path)) as c:
        return sum(1 for _ in c.decode(video=0))


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("clips")
    return [_clip(root / str(s), s) for s in (1, 2, 3)]


@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster of 2 single-threaded worker processes on loopback."""
    from dask.distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=":0")
    yield c.scheduler_address
    c.close()


@pytest.fixture
def mission(tmp_path, clips) -> Path:
    """A folder of recordings: good ones in subfolders, two named alike (day1/cam.mp4,
    day2/cam.mp4), two differing only by extension (day2/cam.mov), a corrupt one and a
    text file that is not taken."""
    m = tmp_path / "mission"
    for rel, src in (("day1/cam.mp4", clips[0]), ("day2/cam.mp4", clips[1]), ("day2/cam.mov", clips[2])):
        (m / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, m / rel)
    (m / "day2" / "broken.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"not a video " * 200)
    (m / "notes.txt").write_text("flight log\n")
    return m


# ---------------------------------------------------------------- inputs, no cluster

def test_outputs_mirror_the_folders_and_never_collide(mission, tmp_path):
    items = collect_inputs([mission])
    outs = {Path(i.source).relative_to(mission).as_posix(): i.output for i in items}
    assert outs == {"day1/cam.mp4": "day1/cam.mp4", "day2/broken.mp4": "day2/broken.mp4",
                    "day2/cam.mp4": "day2/cam.mp4.mp4", "day2/cam.mov": "day2/cam.mov.mp4"}
    # the same file named directly and through its folder is taken once; a second folder with the
    # same layout gets counters
    twin = tmp_path / "twin"
    shutil.copytree(mission, twin)
    items = collect_inputs([mission, twin, mission / "day1" / "cam.mp4"])
    assert len(items) == 8
    names = [i.output.lower() for i in items]
    assert len(set(names)) == 8 and "day1/cam-2.mp4" in names


def test_include_exclude_and_list_files(mission, tmp_path):
    only_mov = collect_inputs([mission], include=["*.mov"])
    assert [Path(i.source).name for i in only_mov] == ["cam.mov"]
    no_day2 = collect_inputs([mission], exclude=["day2/*"])
    assert [Path(i.source).relative_to(mission).as_posix() for i in no_day2] == ["day1/cam.mp4"]
    lst = tmp_path / "list.txt"
    lst.write_text("# recordings to redo\nmission/day1/cam.mp4\n\nmission/day2/cam.mov\n")
    listed = collect_inputs(["@" + str(lst)])
    assert sorted(Path(i.source).name for i in listed) == ["cam.mov", "cam.mp4"]
    with pytest.raises(InputError, match="no such file"):
        collect_inputs([tmp_path / "nowhere"])
    with pytest.raises(InputError, match="no input video"):
        collect_inputs([mission], include=["*.avi"])
    with pytest.raises(InputError, match="output folder cannot be an input folder"):
        collect_inputs([mission], out_dir=mission)
    # an output folder inside an input folder is not searched
    (mission / "stabilized").mkdir()
    shutil.copy(mission / "day1" / "cam.mp4", mission / "stabilized" / "cam.mp4")
    assert len(collect_inputs([mission], out_dir=mission / "stabilized")) == 4
    assert len(collect_inputs([mission])) == 5


def test_fingerprint_and_settings_hash(tmp_path):
    f = tmp_path / "a.bin"
    f.write_bytes(b"x" * 100)
    a = fingerprint(f)
    f.write_bytes(b"y" * 100)
    assert fingerprint(f).head_sha256 != a.head_sha256 and fingerprint(f).size == 100
    # the same settings spelled differently hash alike; different settings do not
    assert settings_hash("default", {}) == settings_hash("default", {"border": steadyframe.config.PRESETS[
        "default"].render.border})
    assert settings_hash("default", {}) != settings_hash("default", {"border": "black"})


def test_dry_run_lists_and_writes_nothing(mission, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["batch", str(mission), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "day2/cam.mov.mp4" in text and "4 to stabilize" in text
    assert not out.exists()


def test_unreachable_scheduler_is_one_clear_error():
    with pytest.raises(SchedulerError, match="cannot reach the Dask scheduler"):
        with dask_client("tcp://127.0.0.1:9", timeout=1):
            pass


def test_report_needs_a_batch_folder(tmp_path):
    with pytest.raises(OutputError, match="no batch manifest"):
        write_report(tmp_path)


# ---------------------------------------------------------------- on the cluster

def test_batch_stabilizes_good_files_records_bad_ones_and_resumes(mission, tmp_path, cluster, capsys):
    out = tmp_path / "out"
    args = ["batch", str(mission), "--out", str(out), "--scheduler", cluster, "--quiet"]
    assert main(args + ["--json"]) == 1  # one file failed
    doc = json.loads(capsys.readouterr().out)
    assert (doc["done"], doc["failed"], doc["skipped"], doc["frames"]) == (3, 1, 0, 3 * N_FRAMES)
    (failure,) = doc["failures"]
    assert failure["input"].endswith("broken.mp4")
    assert "\n" not in failure["error"] and "not a video, or corrupt" in failure["error"]
    for rel in ("day1/cam.mp4", "day2/cam.mp4.mp4", "day2/cam.mov.mp4"):
        assert _frames(out / rel) == N_FRAMES
    assert not (out / "day2" / "broken.mp4").exists()

    # each output is what a single run of the same file gives
    single = steadyframe.stabilize(mission / "day1" / "cam.mp4", tmp_path / "single.mp4").summary
    with sqlite3.connect(out / MANIFEST_NAME) as db:
        rows = {Path(r[0]).relative_to(mission).as_posix(): r[1:] for r in
                db.execute("SELECT input, status, frames, summary, error, thumb_in, thumb_out FROM files")}
    status, frames, summary, error, thumb_in, thumb_out = rows["day1/cam.mp4"]
    s = json.loads(summary)
    assert (status, frames, error) == ("done", N_FRAMES, None)
    for key in ("mean_correction_px", "path_roughness_out_px", "mean_zoom"):
        assert s[key] == single[key]
    assert thumb_in[:2] == thumb_out[:2] == b"\xff\xd8"  # JPEG
    assert rows["day2/broken.mp4"][0] == "failed" and rows["day2/broken.mp4"][5] is None

    # resumed: nothing to do, no output touched
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*.mp4")}
    assert main(args + ["--json", "--resume"]) == 1  # the failure is still reported
    doc = json.loads(capsys.readouterr().out)
    assert (doc["done"], doc["failed"], doc["skipped"]) == (0, 0, 4)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.mp4")} == mtimes

    # asked to retry the failures: only the broken file is tried again (and fails again)
    assert main(args + ["--json", "--resume", "--retry-failed"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert (doc["done"], doc["failed"], doc["skipped"]) == (0, 1, 3)

    # a changed recording, and one left pending by an interrupted run, are redone; nothing else
    shutil.copy(mission / "day2" / "cam.mov", mission / "day1" / "cam.mp4")
    with sqlite3.connect(out / MANIFEST_NAME) as db:
        db.execute("UPDATE files SET status = 'pending' WHERE input LIKE '%day2/cam.mp4'")
    assert main(args + ["--json", "--resume"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert (doc["done"], doc["failed"], doc["skipped"]) == (2, 0, 2)

    # the report: a row per recording, thumbnails embedded, the failure's error
    assert main(["batch", "report", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert page.count("<tr class=") == 4 and page.count("data:image/jpeg;base64,") == 6
    assert "not a video, or corrupt" in page
    with open(out / "report.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert sorted(r["status"] for r in table) == ["done", "done", "done", "failed"]
    assert {r["border"] for r in table} == {steadyframe.config.PRESETS["default"].render.border}


def test_settings_reach_the_workers_and_a_change_reruns(clips, tmp_path, cluster):
    src = tmp_path / "in"
    src.mkdir()
    shutil.copy(clips[0], src / "a.mp4")
    out = tmp_path / "out"
    crop = run_batch([src], out, scheduler=cluster)
    black = run_batch([src], out, options={"border": "black"}, scheduler=cluster, resume=True)
    assert (crop.done, black.done, black.skipped) == (1, 1, 0)  # other settings: not skipped
    with sqlite3.connect(out / MANIFEST_NAME) as db:
        (summary,) = db.execute("SELECT summary FROM files").fetchone()
    assert json.loads(summary)["max_zoom"] == 1.0  # a black border does not zoom


def test_default_local_cluster(clips, tmp_path):
    res = run_batch([clips[0], clips[1]], tmp_path / "out", workers=2)
    assert (res.done, res.failed) == (2, 0)
    # two inputs named alike (shaky.mp4) keep apart
    assert sorted(p.name for p in (tmp_path / "out").glob("*.mp4")) == ["shaky-2.mp4", "shaky.mp4"]


def test_frame_progress_counts_each_written_frame_once():
    from steadyframe.batch.runner import _Progress

    bar = _Progress(2)
    events = [{"source": "a", "stage": "analyze", "done": 10, "total": 10},  # analysis: nothing written yet
              {"source": "a", "stage": "render", "done": 4, "total": 10},
              (123.0, {"source": "a", "stage": "render", "done": 10, "total": 10}),  # as topics deliver them
              {"source": "b", "stage": "stabilize", "done": 7, "total": None},
              {"source": "b", "stage": "stabilize", "done": 7, "total": None}]  # a repeat adds nothing
    for e in events:
        bar.on_event(e)
    assert bar.frames.n == 17
    bar.close()


def test_progress_bars_over_files_and_frames(clips, tmp_path, cluster, monkeypatch, capsys):
    monkeypatch.setenv("STEADYFRAME_PROGRESS", "1")
    res = run_batch([clips[0]], tmp_path / "out", scheduler=cluster, quiet=False)
    err = capsys.readouterr().err
    assert res.done == 1 and "files: 100%" in err and "frames:" in err


def test_an_interrupted_batch_keeps_what_it_finished(clips, tmp_path):
    """Ctrl-C (SIGINT) in the middle: exit status 130, every finished file stays recorded,
    and --resume does only the rest."""
    import signal
    import subprocess
    import sys
    import time

    src = tmp_path / "in"
    src.mkdir()
    for i in range(6):
        shutil.copy(clips[i % 3], src / f"clip{i}.mp4")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "steadyframe", "batch", str(src), "--out", str(out), "--workers", "1", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    def done_rows():
        try:
            with sqlite3.connect(out / MANIFEST_NAME, timeout=5) as db:
                return {r[0] for r in db.execute("SELECT input FROM files WHERE status = 'done'")}
        except sqlite3.Error:
            return set()

    deadline = time.monotonic() + 90
    while not done_rows() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    finished = done_rows()
    assert finished  # at least the first file was recorded before the interrupt
    if len(finished) < 6:  # interrupted in time (else it had finished everything: nothing to check)
        assert proc.returncode == 130
    res = run_batch([src], out, workers=1, resume=True)
    assert res.skipped == len(finished) and res.done == 6 - len(finished) and res.failed == 0
