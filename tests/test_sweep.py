"""Settings against outcomes (litebot.sweep), with stand-ins for the world and the bot, and the
figures drawn from its rows (litebot.viz.run.sweep_figure), and the overshooting robot."""

from types import SimpleNamespace

import numpy as np
import pytest

from litebot.bot import Config
from litebot.sweep import SweepRow, setting_value, sweep_settings, with_setting


def test_with_setting_reaches_into_dataclasses_and_dicts():
    c = with_setting(Config(), "estimate.gms.threshold_factor", 3.0)
    assert c.estimate.gms["threshold_factor"] == 3.0 and c.estimate.gms["with_rotation"] is True
    assert Config().estimate.gms["threshold_factor"] == 6.0  # the original is left alone
    assert with_setting(Config(), "align.threshold_mm", 5.0).align.threshold_mm == 5.0
    assert setting_value(c, "estimate.gms.threshold_factor") == 3.0
    with pytest.raises(KeyError, match="threshold_mm"):
        with_setting(Config(), "align.threshold", 1.0)


class _World:
    built = []

    def __init__(self, trial):
        self.trial, self.closed = trial, False
        _World.built.append(self)

    def check(self, task):
        return _Outcome(self.trial.id != "bad")

    def close(self):
        self.closed = True


class _Outcome:
    def __init__(self, ok):
        self.ok = ok

    def __bool__(self):
        return self.ok


class _Bot:
    def __init__(self, corpus, config):
        self.config = config

    def run(self, robot, task=None):
        n = 8 if self.config.align.threshold_mm < 1 else 2
        align = SimpleNamespace(converged=n < 8, align_seconds=0.1 * n,
                                iterations=[SimpleNamespace(estimate=SimpleNamespace(
                                    matches=[0] * int(self.config.estimate.gms["threshold_factor"])))] * n)
        return SimpleNamespace(status="executed", message=f"task {task}", align=align)


def test_sweep_runs_each_value_on_each_trial_and_shares_the_base():
    _World.built.clear()
    trials = [SimpleNamespace(id="good", task="lego"), SimpleNamespace(id="bad", task="mug")]
    grid = {"align.threshold_mm": [0.5, 2.0], "estimate.gms.threshold_factor": [6.0, 12.0]}
    rows = sweep_settings(trials, None, Config(), grid, make_world=lambda t, c: _World(t),
                          bot_factory=_Bot)
    assert len(rows) == 8 and all(isinstance(r, SweepRow) for r in rows)
    assert len(_World.built) == 6 and all(w.closed for w in _World.built)  # base (2.0, 6.0) once
    by = {(r.setting, r.value, r.trial): r for r in rows}
    assert by[("align.threshold_mm", 0.5, "good")].iterations == 8
    assert by[("align.threshold_mm", 0.5, "good")].converged is False
    assert by[("estimate.gms.threshold_factor", 12.0, "good")].matches == 12
    assert by[("align.threshold_mm", 2.0, "bad")].success is False
    assert by[("align.threshold_mm", 2.0, "good")].message == "task lego"
    assert rows[0].to_json()["setting"] == "align.threshold_mm"
    with pytest.raises(KeyError):
        sweep_settings(trials, None, Config(), {"align.nope": [1]}, make_world=lambda t, c: _World(t),
                       bot_factory=_Bot)


def test_sweep_figure_reduces_over_trials():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from litebot.viz.run import SWEEP_PANELS, sweep_figure, sweep_table

    rows = [SweepRow("align.threshold_mm", v, t, "lego", ok, "executed", True, it, 10, 0.2, 1.0, "")
            for v, t, ok, it in [(1.0, "a", True, 4), (1.0, "b", False, 2), (5.0, "a", True, 2),
                                 (5.0, "b", True, 2)]]
    table = sweep_table(rows, "align.threshold_mm")
    assert table["success"][0].tolist() == [1.0, 5.0] and table["success"][1].tolist() == [0.5, 1.0]
    assert table["iterations"][1].tolist() == [3.0, 2.0]
    fig = sweep_figure(rows, marks={"align.threshold_mm": 2.0})
    assert len(fig.axes) == len(SWEEP_PANELS)
    plt.close(fig)


def test_overshooting_robot_moves_gain_times_the_step():
    from litebot.rotations import axis_angle_to_quat, matrix_angle_between, pose_to_matrix
    from litebot.viz.run import OvershootingRobot

    class Arm:
        X = np.eye(4)

        def ee_pose(self):
            return self.X

        def move_to(self, X, steps=None):
            self.X = X

    arm = Arm()
    target = pose_to_matrix([0.01, 0.02, 0.0], axis_angle_to_quat([0, 0, 1], np.radians(10)))
    OvershootingRobot(arm, gain=2.5).move_to(target)
    assert np.allclose(arm.X[:3, 3], [0.025, 0.05, 0.0])
    assert np.isclose(np.degrees(matrix_angle_between(np.eye(3), arm.X[:3, :3])), 25.0)
