"""The transforms log: every FrameReport field round-trips; malformed files give
one InputError naming the line, never another exception (examples and
property-based tests)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import stat
from enum import Enum

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from steadyframe.transforms_log import FORMAT, TransformsLog, read_log, write_log
from steadyframe.types import FitStatus, FrameReport, InputError, OutputError

EXTS = (".jsonl", ".csv")


def _value(f: dataclasses.Field, i: int, rng):
    """A distinctive value for FrameReport field ``f`` of frame ``i``, by the field's default."""
    default = f.default if f.default is not dataclasses.MISSING else (
        f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
    if f.name == "index":
        return i
    if isinstance(default, np.ndarray):
        return rng.normal(size=default.shape)
    if isinstance(default, Enum):
        members = list(type(default))
        return members[i % len(members)]
    if f.name == "label":  # str | None
        return [None, "left", ""][i % 3] or None
    if isinstance(default, dict):
        return {"features": float(rng.uniform(0, 9)), "fit": float(i) / 7}
    if isinstance(default, list):
        return [i, "x", [1.5, None], {"k": True}][: i % 5]
    if isinstance(default, bool):
        return bool(i % 2)
    if isinstance(default, int):
        return int(rng.integers(0, 5000))
    if isinstance(default, float) or default is None:  # rmse, time
        return float(rng.uniform(0, 3)) if i % 3 else (float("nan") if isinstance(default, float) else None)
    if isinstance(default, str):
        return ["", "klt", "too few inliers: 7 < 12, \"quoted\"\nand a second line"][i % 3]
    raise AssertionError(f"no test value for FrameReport.{f.name}; extend _value")


def _log(n=5, seed=0, cls=FrameReport) -> TransformsLog:
    rng = np.random.default_rng(seed)
    reports = [cls(**{f.name: _value(f, i, rng) for f in dataclasses.fields(cls)}) for i in range(n)]
    mats = [rng.normal(size=(n, 3, 3)) for _ in range(3)]
    header = {"source": "in.mp4", "width": 64, "height": 48, "fps": 30.0, "frames": n,
              "config": {"channel": {"name": "klt"}}}
    return TransformsLog(header, reports, *mats, rng.uniform(1, 1.5, n), {"frames": n, "fps": 12.5})


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b and type(a) is type(b)


@pytest.mark.parametrize("ext", EXTS)
def test_every_report_field_round_trips(tmp_path, ext):
    log = _log()
    back = read_log(write_log(tmp_path / f"t{ext}", log))
    assert len(back.reports) == len(log.reports)
    for r, b in zip(log.reports, back.reports):
        for f in dataclasses.fields(FrameReport):
            assert _same(getattr(r, f.name), getattr(b, f.name)), (f.name, getattr(r, f.name), getattr(b, f.name))
    for m in ("trajectory", "smoothed", "correction", "zoom"):
        np.testing.assert_array_equal(getattr(back, m), getattr(log, m))
    assert back.summary == log.summary
    assert back.header["config"] == log.header["config"] and back.header["format"] == FORMAT


@dataclasses.dataclass
class _Extended(FrameReport):
    """FrameReport as other engineers might grow it: every kind of field."""

    flag: bool = False
    score: float | None = None
    count: int = 0
    tags: list = dataclasses.field(default_factory=list)
    extra: dict = dataclasses.field(default_factory=dict)
    label: str | None = None
    mode: FitStatus = FitStatus.OK


@pytest.mark.parametrize("ext", EXTS)
def test_fields_added_to_the_report_round_trip_without_a_change(tmp_path, ext, monkeypatch):
    import steadyframe.transforms_log as tl

    fields = tl._report_fields(_Extended)
    monkeypatch.setattr(tl, "_REPORT", _Extended)
    monkeypatch.setattr(tl, "_FIELDS", fields)
    monkeypatch.setattr(tl, "_CSV_FIELD", {fd.key: fd for fd in fields})
    scalars, mats = tl._csv_columns()
    monkeypatch.setattr(tl, "_CSV_SCALARS", scalars)
    monkeypatch.setattr(tl, "_CSV_MATS", mats)
    assert {"flag", "score", "count", "tags", "extra", "label", "mode"} <= set(scalars)
    log = _log(6, cls=_Extended)
    back = read_log(write_log(tmp_path / f"t{ext}", log))
    for r, b in zip(log.reports, back.reports):
        assert isinstance(b, _Extended)
        for f in dataclasses.fields(_Extended):
            assert _same(getattr(r, f.name), getattr(b, f.name)), (f.name, getattr(r, f.name), getattr(b, f.name))


@pytest.mark.parametrize("ext", EXTS)
def test_mode_follows_the_umask_and_no_temporary_is_left(tmp_path, ext):
    old = os.umask(0o027)
    try:
        p = write_log(tmp_path / f"t{ext}", _log(2))
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o640  # 0666 less the umask, not mkstemp's 0600
    p.chmod(0o664)
    write_log(p, _log(3))  # replacing keeps the existing file's mode
    assert stat.S_IMODE(p.stat().st_mode) == 0o664
    assert [x.name for x in tmp_path.iterdir()] == [p.name]


def test_unwritable_target_is_one_output_error(tmp_path):
    with pytest.raises(OutputError, match="does not exist"):
        write_log(tmp_path / "no" / "t.jsonl", _log(1))
    (tmp_path / "d.jsonl").mkdir()
    with pytest.raises(OutputError) as ei:
        write_log(tmp_path / "d.jsonl", _log(1))
    assert "\n" not in str(ei.value)
    assert [x.name for x in tmp_path.iterdir()] == ["d.jsonl"]


def _lines(tmp_path, ext=".jsonl") -> list[str]:
    return write_log(tmp_path / f"good{ext}", _log(3)).read_text().splitlines()


def _expect_error(tmp_path, text, ext=".jsonl", line=None, *words) -> str:
    p = tmp_path / f"bad{ext}"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(InputError) as ei:
        read_log(p)
    msg = str(ei.value)
    assert "\n" not in msg and str(p) in msg, msg
    if line is not None:
        assert f"line {line}:" in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def _edit(lines, i, fn):
    rec = json.loads(lines[i])
    fn(rec)
    out = list(lines)
    out[i] = json.dumps(rec)
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("name,change,words", [
    ("no motion", lambda r: r.pop("motion"), ["motion is missing"]),
    ("short motion", lambda r: r.update(motion=[1, 2, 3]), ["motion must be 9 numbers"]),
    ("text in motion", lambda r: r.update(motion=["a"] * 9), ["motion must be a number"]),
    ("infinite matrix", lambda r: r.update(smoothed=[1e400] * 9), ["smoothed must be finite"]),
    ("motion all zeros", lambda r: r.update(motion=[0] * 9), ["motion is degenerate"]),
    ("motion singular", lambda r: r.update(motion=[1, 2, 0, 2, 4, 0, 0, 0, 1]), ["motion is singular"]),
    ("motion huge", lambda r: r.update(motion=[1e300, 0, 0, 0, 1e300, 0, 0, 0, 1]), ["implausibly large"]),
    ("unknown status", lambda r: r.update(status="sideways"), ["status must be one of"]),
    ("index text", lambda r: r.update(index="three"), ["index must be an integer"]),
    ("negative keypoints", lambda r: r.update(keypoints=-4), ["keypoints must be >= 0"]),
    ("zoom zero", lambda r: r.update(zoom=0), ["zoom must be positive"]),
    ("timings a list", lambda r: r.update(timings_ms=[1, 2]), ["timings_ms must be an object"]),
    ("reason a number", lambda r: r.update(reason=5), ["reason must be a string"]),
    ("index repeated", lambda r: r.update(index=0), ["does not follow"]),
])
def test_malformed_frame_names_its_line(tmp_path, name, change, words):
    lines = _lines(tmp_path)
    _expect_error(tmp_path, _edit(lines, 2, change), ".jsonl", 3, *words)


@pytest.mark.parametrize("text,line,words", [
    ("", None, ["empty"]),
    ("[1, 2]\n", 1, ["not a JSON object"]),
    ('{"format": "something-else"}\n', 1, ["not a steadyframe transforms log"]),
    ('{"format": "steadyframe-transforms", "version": "abc"}\n{}\n', 1, ["version must be an integer"]),
    ('{"format": "steadyframe-transforms", "version": 99}\n', None, ["version 99"]),
    ('{"format": "steadyframe-transforms", "version": 1}\n', None, ["no frames"]),
    ('{"format": "steadyframe-transforms", "version": 1}\n{"index": 0\n', 2, ["not valid JSON"]),
    ('{"format": "steadyframe-transforms", "version": 1}\n"just text"\n', 2, ["not a JSON object"]),
    ('{"format": "steadyframe-transforms", "version": 1}\n{"summary": 3}\n', 2, ["summary"]),
    ('{"format": "steadyframe-transforms"}\n' + "[" * 100000 + "\n", 2, []),
    (b'{"format": "steadyframe-transforms"}\n\xff\xfe\n', 2, ["UTF-8"]),
])
def test_malformed_jsonl(tmp_path, text, line, words):
    _expect_error(tmp_path, text, ".jsonl", line, *words)


def test_malformed_csv(tmp_path):
    lines = _lines(tmp_path, ".csv")
    assert lines[0].startswith("# ") and lines[1].startswith("index,")
    _expect_error(tmp_path, "\n".join(lines[1:]), ".csv", 1, "header")
    _expect_error(tmp_path, "\n".join([lines[0], lines[1].replace("motion_4", "nothing")] + lines[2:]), ".csv",
                  2, "motion_4")
    short = list(lines)
    short[3] = short[3].rsplit(",", 2)[0]
    _expect_error(tmp_path, "\n".join(short), ".csv", 4, "cells")
    bad = list(lines)
    bad[2] = bad[2].replace(",ok,", ",sideways,", 1)
    assert bad[2] != lines[2]
    _expect_error(tmp_path, "\n".join(bad), ".csv", 3, "status")
    summary = [x for x in lines if x.startswith("# summary ")]
    assert summary
    _expect_error(tmp_path, "\n".join(lines[:-1] + ["# summary {oops"]), ".csv", len(lines), "summary")


def test_reads_logs_without_the_optional_fields(tmp_path):
    """Older logs (no timings, no channel ...) read with the FrameReport defaults."""
    eye = np.eye(3).ravel().tolist()
    p = tmp_path / "old.jsonl"
    p.write_text(json.dumps({"format": FORMAT, "version": 1}) + "\n"
                 + json.dumps({"index": 0, "motion": eye, "trajectory": eye, "smoothed": eye,
                               "correction": eye, "extra": "ignored"}) + "\n")
    log = read_log(p)
    r = log.reports[0]
    assert r.status is FitStatus.OK and r.timings_ms == {} and r.time is None and math.isnan(r.rmse)
    assert log.zoom.tolist() == [1.0]


# ------------------------------------------------------------ property-based

_SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
_json = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                 max_size=4),
                     max_leaves=12)


def _read_or_input_error(path) -> TransformsLog | None:
    try:
        log = read_log(path)
    except InputError as e:
        assert "\n" not in str(e)
        return None
    assert len(log.reports) == len(log.zoom) == len(log.trajectory) > 0
    return log


@_SETTINGS
@given(data=st.binary(max_size=400), ext=st.sampled_from(EXTS))
def test_arbitrary_bytes_give_a_log_or_input_error(tmp_path, data, ext):
    p = tmp_path / f"x{ext}"
    p.write_bytes(data)
    _read_or_input_error(p)


@_SETTINGS
@given(data=st.data(), ext=st.sampled_from(EXTS))
def test_mutated_valid_logs_give_a_log_or_input_error(tmp_path, data, ext):
    lines = write_log(tmp_path / f"v{ext}", _log(3, seed=1)).read_text().splitlines(keepends=True)
    action = data.draw(st.sampled_from(["replace", "insert", "delete", "truncate", "cell"]))
    i = data.draw(st.integers(0, len(lines) - 1))
    if action == "replace":
        lines[i] = data.draw(st.text(max_size=60)) + "\n"
    elif action == "insert":
        lines.insert(i, data.draw(st.text(max_size=60)) + "\n")
    elif action == "delete":
        del lines[i]
    elif action == "truncate":
        lines[i] = lines[i][: data.draw(st.integers(0, max(0, len(lines[i]) - 1)))]
        lines = lines[: i + 1]
    elif ext == ".jsonl":  # "cell": one value of one record replaced by arbitrary JSON
        try:
            rec = json.loads(lines[i])
        except ValueError:
            rec = None
        if isinstance(rec, dict) and rec:
            key = data.draw(st.sampled_from(sorted(rec)))
            rec[key] = data.draw(_json)
            lines[i] = json.dumps(rec) + "\n"
    else:  # "cell" in CSV: one cell replaced by arbitrary text
        cells = lines[i].rstrip("\n").split(",")
        j = data.draw(st.integers(0, len(cells) - 1))
        cells[j] = data.draw(st.text(max_size=12))
        lines[i] = ",".join(cells) + "\n"
    p = tmp_path / f"m{ext}"
    p.write_bytes("".join(lines).encode("utf-8", "surrogatepass"))  # lone surrogates: invalid UTF-8
    _read_or_input_error(p)


_text_values = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=20)
_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def _reports(draw):
    n = draw(st.integers(1, 4))
    out = []
    for i in range(n):
        kw = {}
        for f in dataclasses.fields(FrameReport):
            if f.name == "index":
                kw[f.name] = i * draw(st.integers(1, 3)) + (out[-1].index + 1 if out else 0)
            elif f.name == "time":
                kw[f.name] = draw(st.none() | _finite)
            elif f.name in ("n_keypoints", "n_matches", "n_inliers"):
                kw[f.name] = draw(st.integers(0, 10**12))
            elif f.name == "rmse":
                kw[f.name] = draw(_finite | st.just(float("nan")))
            elif f.name == "status":
                kw[f.name] = draw(st.sampled_from(list(FitStatus)))
            elif f.name == "motion":
                kw[f.name] = np.eye(3) + np.array(draw(st.lists(st.floats(-0.5, 0.5), min_size=9, max_size=9))
                                                  ).reshape(3, 3) * np.array([[1, 1, 100], [1, 1, 100], [0, 0, 0]])
            elif f.name == "timings_ms":
                kw[f.name] = draw(st.dictionaries(_text_values, _finite, max_size=3))
            elif f.default is not dataclasses.MISSING and isinstance(f.default, str):
                kw[f.name] = draw(_text_values)
        out.append(FrameReport(**kw))
    return out


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(reports=_reports(), ext=st.sampled_from(EXTS))
def test_any_valid_reports_round_trip(tmp_path, reports, ext):
    n = len(reports)
    rng = np.random.default_rng(n)
    log = TransformsLog({"source": "in.mp4"}, reports, *[rng.normal(size=(n, 3, 3)) for _ in range(3)],
                        rng.uniform(1, 2, n))
    back = read_log(write_log(tmp_path / f"p{ext}", log))
    for r, b in zip(reports, back.reports):
        for f in dataclasses.fields(FrameReport):
            assert _same(getattr(r, f.name), getattr(b, f.name)), (f.name, getattr(r, f.name), getattr(b, f.name))
