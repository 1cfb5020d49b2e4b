"""The results explorer of notebook 10: pick a trial of a finished sweep, read its record and
failure cause, and re-run it to see its captures, matches and error curve.

A sweep's records keep numbers only, so the pictures come from running the trial again
(:func:`litebot.viz.evaluate.replay_trial`, some seconds): the panel does that when its button
is pressed, not when the pick changes, and keeps each re-run for the next time it is picked.
The re-run is a plain callback ``replay(run, trial_id) -> TrialReplay``, so a test can drive the
panel without a browser or a simulator. Nothing here displays anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

from ..viz import figure_png as _render


@dataclass
class ResultsPanelState:
    """What the panel shows now; updated in place.

    Attributes
    ----------
    pick : tuple of (str, str)
        The (run key, trial id) picked.
    stored : dict
        Its record in ``results.json``.
    replay : litebot.viz.evaluate.TrialReplay or None
        Its re-run, once the button asked for it.
    png : bytes
        The re-run's figure (:func:`litebot.viz.evaluate.replay_figure`), empty before.
    replays : dict
        Every re-run so far and its figure, ``{pick: (TrialReplay, png)}``.
    """

    pick: tuple = None
    stored: dict = None
    replay: object = None
    png: bytes = b""
    replays: dict = field(default_factory=dict)


def results_panel(out, replay: Optional[Callable] = None, pick: Optional[tuple] = None, **replay_kw):
    """A dropdown over every trial of the sweep in folder ``out``, its record, and a button that
    re-runs it and draws what the record only counts.

    Parameters
    ----------
    out : str or Path
        A folder written by :func:`litebot.evaluate.run_sweep` or ``litebot eval --out``.
    replay : callable, optional
        ``replay(run, trial_id) -> TrialReplay``; by default
        :func:`litebot.viz.evaluate.replay_trial` on ``out`` with ``replay_kw`` (``demos``,
        ``demo_poses``, ``simulator``).
    pick : (str, str), optional
        The (run key, trial id) shown first; the first failed trial when None (else the first).

    Returns
    -------
    ipywidgets.VBox
        With ``.controls`` (``trial``: the dropdown, ``rerun``: the button), ``.state``
        (:class:`ResultsPanelState`) and ``.rerun()`` (what the button does).
    """
    import ipywidgets as w
    import matplotlib.pyplot as plt

    from ..viz.evaluate import (TrialReplay, replay_figure, replay_markdown, replay_trial,
                                stored_record, trial_choices)

    if replay is None:
        def replay(run, trial_id):
            return replay_trial(out, run, trial_id, **replay_kw)

    choices = trial_choices(out)
    if pick is None:
        failed = [v for label, v in choices if not label.endswith("| ok")]
        pick = (failed or [choices[0][1]])[0]
    dropdown = w.Dropdown(options=choices, value=tuple(pick), description="trial",
                          layout=w.Layout(width="30em"))
    button = w.Button(description="re-run to draw it", button_style="primary")
    record, image = w.HTML(), w.Image(format="png")
    state = ResultsPanelState()

    def show(_=None):
        state.pick = dropdown.value
        state.stored = stored_record(out, *state.pick)
        state.replay, state.png = state.replays.get(state.pick, (None, b""))
        shown = state.replay or TrialReplay(state.pick[0], state.stored, state.stored, None, None)
        record.value = _html(replay_markdown(shown))
        image.value = state.png
        button.disabled = state.replay is not None

    def rerun(_=None):
        if state.pick not in state.replays:
            got = replay(*state.pick)
            fig = replay_figure(got)
            state.replays[state.pick] = (got, _render(fig, dpi=72))
            plt.close(fig)
        show()
        return state.replay

    show()
    dropdown.observe(show, names="value")
    button.on_click(rerun)
    box = w.VBox([w.HBox([dropdown, button]), record, image])
    box.controls, box.state, box.rerun = {"trial": dropdown, "rerun": button}, state, rerun
    return box


def _html(markdown: str) -> str:
    """The few markdown marks :func:`litebot.viz.evaluate.replay_markdown` uses, as HTML."""
    import html
    import re

    text = html.escape(markdown).replace("  \n", "<br>")
    return re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", text)
