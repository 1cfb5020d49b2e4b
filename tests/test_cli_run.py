"""``litebot run`` writes its report, figures and GIF."""

import json

from litebot.cli import main


def test_run_writes_report_figures_and_gif(tmp_path, capsys):
    code = main(["run", "--out", str(tmp_path), "--gif-pieces", "2"])
    out = capsys.readouterr().out
    folder = tmp_path / "mug-1"
    report = json.loads((folder / "report.json").read_text())
    assert report["trial"]["id"] == "mug-1" and report["demo"] == "mug"
    assert report["task_check"]["success"] and code == 0, out
    assert (folder / "error_curve.png").stat().st_size > 1000
    assert len(list(folder.glob("matches_*.png"))) == len(report["align"]["iterations"])
    gif = (folder / "run.gif").read_bytes()
    assert gif[:6] in (b"GIF89a", b"GIF87a")
    from PIL import Image
    with Image.open(folder / "run.gif") as im:
        assert im.size == (240, 180) and 10 <= im.n_frames <= 60
    assert "task check (simulator): SUCCESS" in out
    memory = report["memory"]
    assert memory["simulator"] == "process" and memory["simulator_peak_rss_mib"] > 50
    assert "MiB LiteBot's process" in out and "MiB the simulator's" in out
    # how far the object moved and turned, not the offset's translation about the world origin
    # (the mug of mug-1 moved 5 cm from its demonstration's place and turned -30 degrees)
    import re
    moved = re.search(r"the object moved ([\d.]+) cm and turned ([-+\d.]+) deg", out)
    assert moved, out
    assert abs(float(moved.group(1)) - 5.0) < 1.0 and abs(float(moved.group(2)) + 30.0) < 3.0, moved.group(0)
    assert len(report["offset"]) == 4  # the matrix itself stays in report.json


def test_run_bad_arguments(capsys):
    assert main(["run", "--trial", "x"]) == 2
    assert "--suite" in capsys.readouterr().err
    assert main(["run", "--preset", "nope"]) == 2


def test_run_with_an_unknown_task_names_the_corpus_tasks(tmp_path, capsys):
    assert main(["run", "--task", "teapot", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "ConfigError" in err and "no demonstration of task 'teapot'" in err and "'mug'" in err
