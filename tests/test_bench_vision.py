"""benchmarks/vision_stages.py's ``--set``: a candidate setting reaches the estimate's config, an
unknown name stops the script before anything is rendered or timed."""

import importlib.util
from pathlib import Path

import pytest

from litebot.estimate import EstimateConfig
from litebot.settings import SettingError, parse_setting

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "vision_stages.py"


def _load():
    spec = importlib.util.spec_from_file_location("litebot_bench_vision_stages", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


bench = _load()


def test_settings_reach_the_config_dotted_into_its_dicts():
    config = bench.estimate_config([parse_setting("features.fastThreshold=3"),
                                    parse_setting("n_yaw=6"), parse_setting("icp_accept_m=None")])
    assert config.features == {**EstimateConfig().features, "fastThreshold": 3}
    assert config.n_yaw == 6 and config.icp_accept_m is None
    assert bench.estimate_config() == EstimateConfig()  # no --set: the defaults, the figure


def test_an_unknown_setting_is_refused_before_any_run(capsys, monkeypatch):
    with pytest.raises(SettingError, match="fastThreshold"):
        bench.estimate_config([("features.fast_threshold", 3)])
    monkeypatch.setattr(bench, "speed_probe_ms", lambda: pytest.fail("the probe ran"))
    with pytest.raises(SystemExit) as stop:
        bench.main(["--set", "nyaw=6"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--set" in err and "nyaw" in err and "n_yaw" in err  # what exists is named
    with pytest.raises(SystemExit) as stop:
        bench.main(["--set", "n_yaw"])
    assert stop.value.code == 2 and "NAME=VALUE" in capsys.readouterr().err
