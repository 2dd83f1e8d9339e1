"""``steadyframe synth`` and ``steadyframe evaluate`` end to end (in-process main())."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from steadyframe.cli import main


def no_nan(text: str):
    def bad(c):
        raise ValueError(f"{c} in JSON")

    return json.loads(text, parse_constant=bad)


def one_line_error(capsys, code):
    assert code != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("steadyframe: error: "), err
    return err[0]


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    assert main(["synth", str(d / "c"), "--size", "240x136", "--frames", "30", "--path", "pan",
                 "--jitter", "vibration", "--intensity", "high", "--seed", "2", "--json"]) == 0
    return d / "c"


def test_synth_json(tmp_path, capsys):
    code = main(["synth", str(tmp_path / "s"), "--size", "96x64", "--frames", "12", "--jitter", "impacts",
                 "--intensity", "low", "--noise", "2", "--blur", "0.5", "--moving-object", "--low-light",
                 "--codec", "ffv1", "--photo", "coffee", "--json"])
    assert code == 0
    doc = no_nan(capsys.readouterr().out)
    assert doc["intensity"] == "low" and doc["shake_mean_displacement_px"] < 1
    assert doc["spec"]["n_frames"] == 12 and doc["spec"]["moving_object"] is True
    for k in ("shaky", "ideal", "truth"):
        assert Path(doc["files"][k]).is_file()
    assert doc["files"]["shaky"].endswith(".mkv")
    truth = json.loads(Path(doc["files"]["truth"]).read_text())
    assert len(truth["motions"]) == 11


def test_synth_text_and_bad_size(tmp_path, capsys):
    assert main(["synth", str(tmp_path / "t"), "--size", "64x48", "--frames", "5"]) == 0
    out = capsys.readouterr().out
    assert "medium intensity" in out and "shaky" in out
    line = one_line_error(capsys, main(["synth", str(tmp_path / "u"), "--size", "big"]))
    assert "--size" in line
    one_line_error(capsys, main(["synth", str(tmp_path / "u"), "--photo", str(tmp_path / "none.png")]))


def test_evaluate_json_report(synth_dir, tmp_path, capsys):
    from steadyframe.api import stabilize

    stab = tmp_path / "stab.mp4"
    stabilize(synth_dir / "shaky.mp4", stab)
    code = main(["evaluate", str(stab), "--reference", str(synth_dir / "shaky.mp4"),
                 "--ideal", str(synth_dir / "ideal.mkv"), "--report", str(tmp_path / "rep"), "--json"])
    assert code == 0
    doc = no_nan(capsys.readouterr().out)
    assert doc["video"]["itf_db"] > doc["reference"]["itf_db"]
    assert doc["residual_jitter"]["video_px"] < doc["residual_jitter"]["reference_px"]
    page = (tmp_path / "rep" / "report.html").read_text()
    assert doc["report"] == str(tmp_path / "rep" / "report.html")
    assert page.count('src="data:image/png;base64,') >= 8   # 6 plots + stills
    assert "<table>" in page and "four-panel still" in page
    assert "http://" not in page and "https://" not in page   # self-contained


def test_evaluate_text(synth_dir, capsys):
    assert main(["evaluate", str(synth_dir / "shaky.mp4"), "--max-frames", "10", "-q"]) == 0
    out = capsys.readouterr().out
    assert "inter-frame PSNR (ITF)" in out and "high" in out


def test_evaluate_bad_inputs(synth_dir, tmp_path, capsys):
    one_line_error(capsys, main(["evaluate", str(tmp_path / "missing.mp4")]))
    txt = tmp_path / "n.mp4"
    txt.write_text("nope\n" * 30)
    one_line_error(capsys, main(["evaluate", str(txt)]))
    one_line_error(capsys, main(["evaluate", str(synth_dir / "shaky.mp4"), "--max-frames", "1"]))
    f = tmp_path / "file"
    f.write_text("x")
    line = one_line_error(capsys, main(["evaluate", str(synth_dir / "shaky.mp4"), "--report", str(f)]))
    assert "report" in line


def test_report_does_not_follow_a_planted_temporary_link(synth_dir, tmp_path):
    from steadyframe.evaluate import evaluate
    from steadyframe.viz import write_report

    folder = tmp_path / "rep"
    folder.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    for name in (".report.html.tmp", ".report.html.part"):
        (folder / name).symlink_to(victim)
    result = evaluate(synth_dir / "shaky.mp4", max_frames=6, bundled=False)
    path = write_report(result, folder, stills=0)
    assert victim.read_text() == "keep me"
    assert "<html" in Path(path).read_text()
    leftovers = [p.name for p in folder.iterdir() if p.name not in
                 ("report.html", ".report.html.tmp", ".report.html.part")]
    assert leftovers == []
