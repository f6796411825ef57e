"""The norm behind steps.md's figures (table `norm_series`): the step-detection window and the
envelope of a recording without labels."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from pipeline.recording import MODE_FIGURE_BINS, STEP_FIGURE_LEAD_S, STEP_FIGURE_S, envelope, norm_series


def test_envelope_keeps_every_bins_extremes_and_short_series_whole():
    rng = np.random.default_rng(1)
    y = rng.normal(size=10_001)
    y[1234], y[8765] = 9.0, -9.0
    i = envelope(y.size, y, 50)
    assert i.size <= 100 and np.all(np.diff(i) > 0)
    assert 1234 in i and 8765 in i
    edges = np.linspace(0, y.size, 51).astype(int)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        assert a + np.argmax(y[a:b]) in i and a + np.argmin(y[a:b]) in i
    assert np.array_equal(envelope(100, y[:100], 50), np.arange(100))


def test_norm_series_windows_the_first_step_and_envelopes_unlabelled_recordings():
    fs = 25.0
    t = np.arange(0, 600, 1 / fs)
    pre = SimpleNamespace(t_s=t, norm=9.81 + np.sin(2 * np.pi * 1.8 * t))
    steps = pd.DataFrame({"t_start_s": [30.0, 30.6, 31.2]})
    got = norm_series(pre, steps, labelled=True)
    assert set(got.figure) == {"step_detection"}
    assert got.t_s.min() >= 30.0 - STEP_FIGURE_LEAD_S - 1e-9
    assert got.t_s.max() <= 30.0 - STEP_FIGURE_LEAD_S + STEP_FIGURE_S + 1e-9
    assert len(got) == round(STEP_FIGURE_S * fs) + 1
    got = norm_series(pre, steps, labelled=False)
    modes = got[got.figure == "motion_modes"]
    assert 0 < len(modes) <= 2 * MODE_FIGURE_BINS
    assert np.isclose(modes.norm_ms2.max(), pre.norm.max()) and np.isclose(modes.norm_ms2.min(), pre.norm.min())
    assert norm_series(pre, None, labelled=False).empty


def test_norm_series_shows_a_periodic_stretch_without_steps_when_there_is_one():
    """A recording the cadence check flags for periodic motion with no step (steps from 30 s, walking
    from 0 s): the figure's excerpt starts at that stretch, so it shows what the warning says."""
    fs = 25.0
    t = np.arange(0, 600, 1 / fs)
    pre = SimpleNamespace(t_s=t, norm=9.81 + np.sin(2 * np.pi * 1.8 * t))
    steps = pd.DataFrame({"t_start_s": [30.0, 30.6, 31.2]})
    got = norm_series(pre, steps, labelled=True, focus_s=4.0)
    assert got.t_s.min() == pytest.approx(4.0 - STEP_FIGURE_LEAD_S, abs=1 / fs)
    assert got.t_s.max() <= 4.0 - STEP_FIGURE_LEAD_S + STEP_FIGURE_S + 1e-9
    assert norm_series(pre, steps, labelled=True, focus_s=float("nan")).t_s.min() >= 30.0 - STEP_FIGURE_LEAD_S - 1e-9


def test_the_figure_starts_at_the_stretch_its_caption_names():
    """newuser5 N7: steps.md captioned ipol_4-6's figure 'doubtful count of segment stand_after,
    20.1–32.5 s' and showed 2.6–12.6 s of steady walking. The focus follows the caption's row: the
    largest |disagreement|, its periodic stretch with no step, else its first step."""
    from pipeline.recording import figure_focus

    nan = float("nan")
    cad = pd.DataFrame({"scope": ["recording", "segment", "segment"], "segment_id": ["all", "walk", "stand_after"],
                        "start_s": [0.0, 5.0, 20.1], "end_s": [32.5, 20.1, 32.5],
                        "cadence_disagreement": [0.05, -0.02, 1.5], "silent_start_s": [nan, nan, nan],
                        "flagged": [False, False, True]})
    starts = np.concatenate([np.arange(5.0, 20.0, 0.55), [23.7, 24.3, 24.9, 25.4, 25.8]])
    assert figure_focus(cad, starts) == pytest.approx(23.7)
    cad.loc[0, ["flagged", "cadence_disagreement", "silent_start_s"]] = [True, -2.0, 0.5]
    assert figure_focus(cad, starts) == pytest.approx(0.5)  # the recording row now leads: its silent stretch
    cad.loc[0, "silent_start_s"] = nan
    assert figure_focus(cad, starts) is None  # a doubtful whole recording with no stretch: its first step
    assert figure_focus(cad.assign(flagged=False), starts) is None
