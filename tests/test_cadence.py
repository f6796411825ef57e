"""pipeline.signal.cadence: the independent cadence estimate and the count check (synthetic truth)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.signal.cadence import (
    MIN_BOUT_STEPS,
    CadenceParams,
    autocorrelation,
    cadence_track,
    check_counts,
    count_resolution,
    expected_steps,
    step_period,
)

FS = 25.0


def _steps_signal(cadence, duration_s, rng, amp=2.0, noise=0.05):
    """A trunk-like norm: one cycle per step, m/s²."""
    t = np.arange(0, duration_s, 1 / FS)
    return t, 9.81 + amp * np.sin(2 * np.pi * cadence * t) + rng.normal(0, noise, t.size)


def _stride_signal(cadence, duration_s, rng):
    """A norm that shows the stride: a large peak per stride, a small bump per other step."""
    t = np.arange(0, duration_s, 1 / FS)
    f = cadence / 2  # strides/s
    ph = (t * f) % 1.0
    x = 9.81 + 5.0 * np.exp(-((ph - 0.25) / 0.07) ** 2) + 1.0 * np.exp(-((ph - 0.75) / 0.07) ** 2) - 1.5
    return t, x + rng.normal(0, 0.05, t.size)


def test_autocorrelation_of_a_sine_hand_worked():
    t = np.arange(200) / FS
    r = autocorrelation(np.sin(2 * np.pi * 1.0 * t), 30)
    assert r[0] == pytest.approx(1.0)
    assert r[25] == pytest.approx(1.0, abs=1e-6)  # one period
    assert r[12] < -0.99 or r[13] < -0.99  # half a period


@pytest.mark.parametrize("cadence", [0.5, 1.0, 1.8, 3.0])
def test_step_period_of_steps(cadence, rng):
    _, x = _steps_signal(cadence, 12.0, rng)
    period, r = step_period(x, FS, CadenceParams())
    assert 1 / period == pytest.approx(cadence, rel=0.05)
    assert r > 0.9


@pytest.mark.parametrize("cadence", [1.6, 2.0])
def test_step_period_of_a_stride_showing_placement(cadence, rng):
    _, x = _stride_signal(cadence, 12.0, rng)
    period, _ = step_period(x, FS, CadenceParams())
    assert 1 / period == pytest.approx(cadence, rel=0.05)  # two steps per stride, not one


def test_track_counts_a_walk_between_standing(rng):
    # 4 s standing, 20 s at 1.8 steps/s, 4 s standing: 36 steps
    t, x = _steps_signal(1.8, 28.0, rng)
    walk = (t >= 4) & (t < 24)
    x = np.where(walk, x, 9.81 + rng.normal(0, 0.02, t.size))
    tr = cadence_track(t, x, FS)
    n, t_per, cad = expected_steps(tr, 0.0, 28.0)
    assert n == pytest.approx(36, rel=0.08)
    assert t_per == pytest.approx(20, rel=0.1)
    assert cad == pytest.approx(1.8, rel=0.03)


def test_check_flags_disagreement_and_silent_walking(rng):
    t, x = _steps_signal(2.0, 30.0, rng)
    tr = cadence_track(t, x, FS)
    true_starts = np.arange(0.0, 30.0, 0.5)
    ok = check_counts(tr, true_starts, [("segment", "a", 5.0, 25.0, 40)])
    assert not ok.flagged.iloc[0] and abs(ok.cadence_disagreement.iloc[0]) < 0.05
    short = check_counts(tr, true_starts, [("segment", "a", 5.0, 25.0, 30)])
    assert short.flagged.iloc[0] and "cadence implies 40" in short.reason.iloc[0]
    # no step detected in 12–20 s of clear walking: the silent stretch is named
    holes = true_starts[(true_starts < 12) | (true_starts > 20)]
    silent = check_counts(tr, holes, [("segment", "a", 5.0, 25.0, 40)])
    assert silent.flagged.iloc[0] and silent.silent_periodic_s.iloc[0] == pytest.approx(9.0, abs=0.3)  # 11.5 → 20.5 s
    assert "no step for" in silent.reason.iloc[0]
    assert silent.silent_start_s.iloc[0] == pytest.approx(11.5, abs=0.3)  # where steps.md's figure starts
    assert np.isnan(ok.silent_start_s.iloc[0])


def test_standing_implies_no_steps(rng):
    t = np.arange(0, 20, 1 / FS)
    x = 9.81 + rng.normal(0, 0.02, t.size)
    tr = cadence_track(t, x, FS)
    assert expected_steps(tr, 0, 20)[0] < 1
    out = check_counts(tr, np.zeros(0), [("recording", "all", 0.0, 20.0, 0)])
    assert not out.flagged.iloc[0]


def test_a_still_sensor_humming_periodically_implies_no_steps(rng):
    """A still IMU whose norm carries a 1.7 Hz hum of 0.02 m/s² (a fan, mains beat) is as periodic
    as a walk, but far below what a step moves (the ADIS16405 log lying still for 2.8 h was read
    as 1026 steps); a walk of the same shape at 1 m/s² is still periodic."""
    t = np.arange(0, 30, 1 / FS)
    hum = 9.81 + 0.02 * np.sin(2 * np.pi * 1.7 * t) + rng.normal(0, 0.003, t.size)
    tr = cadence_track(t, hum, FS)
    assert cadence_track(t, hum, FS, params=CadenceParams(min_motion_std_ms2=0.0)).periodic.any()
    assert not tr.periodic.any()
    assert expected_steps(tr, 0, 30)[0] < 1
    assert not check_counts(tr, np.zeros(0), [("recording", "all", 0.0, 30.0, 0)]).flagged.iloc[0]
    walk = 9.81 + 1.0 * np.sin(2 * np.pi * 1.7 * t) + rng.normal(0, 0.003, t.size)
    assert expected_steps(cadence_track(t, walk, FS), 0, 30)[0] == pytest.approx(51, rel=0.05)


def test_bad_params_raise():
    with pytest.raises(ValueError):
        CadenceParams(min_cadence_sps=4.0)
    with pytest.raises(ValueError):
        CadenceParams(min_periodicity=1.5)


# ----------------------------------------------------------------- in the pipeline's tables


def _run(tmp_path, toml: str = ""):
    import duckdb
    from helpers import recording_row, write_manifest, write_walk

    from pipeline import run as runmod

    data = tmp_path / "data"
    write_walk(data / "w.csv", duration_s=30.0)  # 2 steps/s throughout: 60 steps
    write_manifest(data, [recording_row("w", "w.csv", true_steps="60")])
    if toml:
        (data / "pdr-batch.toml").write_text(toml)
    runmod.run_pipeline(data, tmp_path / "out", progress=False)
    return duckdb.connect(str(tmp_path / "out" / "results.duckdb"), read_only=True)


@pytest.mark.slow
def test_count_check_in_the_tables(tmp_path):
    con = _run(tmp_path)
    cad, n_cad, flagged = con.execute("select cadence_sps, cadence_steps, cadence_flagged from step_count_errors").fetchone()
    assert cad == pytest.approx(2.0, rel=0.03) and n_cad == pytest.approx(60, rel=0.1) and not flagged
    assert con.execute("select count(*) from step_cadence where scope = 'recording' and not flagged").fetchone()[0] == 1
    warnings = con.execute("select warnings from recordings").fetchone()[0] or ""
    assert "doubtful step count" not in warnings


@pytest.mark.slow
def test_a_walk_with_no_detected_step_is_flagged_and_kept(tmp_path):
    # a detector that cannot see these steps (peak-height floor far above the 2.5 m/s² amplitude)
    con = _run(tmp_path, "[steps]\nmin_peak_height_ms2 = 20.0\n")
    row = con.execute("select true_steps, detected_steps, rel_error, cadence_flagged, cadence_reason "
                      "from step_count_errors").fetchone()
    assert row[:3] == (60, 0, -1.0)  # the segment stays, with 0 detected
    assert row[3] and "periodic motion with no step" in row[4]
    warnings = con.execute("select warnings from recordings").fetchone()[0]
    assert "doubtful step count in recording" in warnings
    page = (tmp_path / "out" / "steps.md").read_text()
    doubtful = page[page.index("## Doubtful step counts"):]
    rows = [ln for ln in doubtful.splitlines() if ln.startswith("| w |")]
    assert rows and all("periodic motion with no step for" in ln for ln in rows)  # the flagged rows of steps.md


def test_count_resolution_hand_worked():
    # 10 slots of 0.5 s: 4 periodic at 2 steps/s, then 6 not; fs 25 Hz
    t0 = np.arange(10) * 0.5
    per = np.arange(10) < 4
    tr = pd.DataFrame({"t_s": t0 + 0.25, "t0_s": t0, "t1_s": t0 + 0.5, "cadence_sps": np.where(per, 2.0, np.nan),
                       "periodicity": 0.9, "periodic": per,
                       "cadence_resolution_sps": np.where(per, 2.0 ** 2 / (2 * FS), np.nan)})
    # one end inside [0, 5): 2 steps/s × (0.25 + 0.5) s; lag: 0.08 steps/s × 2 s periodic
    assert count_resolution(tr, 0.0, 5.0) == pytest.approx(2.0 * 0.75 + 0.08 * 2.0)
    # a span inside the periodic stretch has no end of its own: only the lag term
    assert count_resolution(tr, 0.0, 1.5) == pytest.approx(0.08 * 1.5)
    # a run of 0.5 s inside the span cannot be wrong by more than itself: 2 steps/s × 0.5 s
    assert count_resolution(tr, 1.5, 5.0) == pytest.approx(2.0 * 0.5 + 0.08 * 0.5)
    # flickering: isolated periodic slots are each uncertain by at most their own length
    flick = tr.assign(periodic=np.arange(10) % 3 == 0, cadence_sps=2.0, cadence_resolution_sps=0.08)
    assert count_resolution(flick, 0.25, 5.0) == pytest.approx(2.0 * (0.25 + 0.5 + 0.5 + 0.5) + 0.08 * 1.75)
    assert count_resolution(tr, 3.0, 5.0) == 0.0  # nothing periodic


def test_standing_beside_a_walk_is_not_doubtful_but_a_short_count_is(rng):
    # 20 s at 1.6 steps/s between 6 s of standing: the standing segments get ~1 implied step from
    # the walk's edge, which the estimate cannot resolve; 5 steps missing in the walk can be
    t, x = _steps_signal(1.6, 32.0, rng)
    walk = (t >= 6) & (t < 26)
    x = np.where(walk, x, 9.81 + rng.normal(0, 0.02, t.size))
    tr = cadence_track(t, x, FS)
    starts = np.arange(6.0, 26.0, 1 / 1.6)
    spans = [("segment", "before", 0.0, 6.0, 0), ("segment", "walk", 6.0, 26.0, 32), ("segment", "after", 26.0, 32.0, 0)]
    out = check_counts(tr, starts, spans).set_index("segment_id")
    assert out.loc["before", "cadence_steps"] > 0.3 or out.loc["after", "cadence_steps"] > 0.3  # the edge effect is there
    assert not out.loc["before", "flagged"] and not out.loc["after", "flagged"]
    assert not out.loc["walk", "flagged"]
    short = check_counts(tr, starts[5:], [("segment", "walk", 6.0, 26.0, 27)]).iloc[0]
    assert short.count_resolution_steps < 5 and short.flagged and "27 steps detected" in short.reason


def test_a_short_bout_the_estimate_cannot_confirm_is_flagged(rng):
    # 5 s of walking at 1.6 steps/s (8 steps) between standing, in a segment a second longer at
    # each end: the walk's two ends lie inside it, and the estimate implies ~10 steps, ± ~2.6.
    # 8 detected (the true count) differs by > 10 % but within that: flagged as not confirmed
    t, x = _steps_signal(1.6, 15.0, rng)
    walk = (t >= 5) & (t < 10)
    x = np.where(walk, x, 9.81 + rng.normal(0, 0.02, t.size))
    tr = cadence_track(t, x, FS)
    starts = np.arange(5.0, 10.0, 1 / 1.6)
    row = check_counts(tr, starts, [("segment", "bout", 4.0, 11.0, 8)]).iloc[0]
    assert abs(8 - row.cadence_steps) > 0.1 * row.cadence_steps
    assert abs(8 - row.cadence_steps) <= row.count_resolution_steps
    assert row.flagged and "not confirmed" in row.reason
    # within 10 % of the estimate: not flagged; a standing segment beside the walk is not either
    n = int(round(row.cadence_steps))
    assert not check_counts(tr, starts, [("segment", "bout", 4.0, 11.0, n)]).flagged.iloc[0]
    assert not check_counts(tr, starts, [("segment", "before", 0.0, 5.0, 0)]).flagged.iloc[0]


# ----------------------------------------------------------------- the batched track


def _track_one_window_at_a_time(t, x, fs, piece, p):
    """The cadence track as it was computed before the windows were batched (an oracle): every
    window on its own through :func:`pipeline.signal.cadence._step_periods` with one row."""
    from pipeline.signal.cadence import ACTIVITY_MARGIN_S, _step_periods

    half = int(round(p.window_s * fs / 2))
    hop = max(1, int(round(p.hop_s * fs)))
    near = int(round(ACTIVITY_MARGIN_S * fs))
    rows = []
    for k in np.unique(piece):
        sel = np.flatnonzero(piece == k)
        if sel.size < half:
            continue
        for c in range(hop // 2, sel.size, hop):
            a, b = max(0, c - half), min(sel.size, c + half)
            if b - a < half:
                continue
            w = x[sel[a:b]]
            period, r, stride = (float(v[0]) for v in _step_periods(w[None, :], fs, p))
            ok = bool(np.isfinite(period) and r >= p.min_periodicity)
            if ok and p.activity_rel > 0:
                s0, s1 = max(0, c - hop // 2 - near), min(sel.size, c - hop // 2 + hop + near)
                slot_std = float(np.std(x[sel[s0:s1]]))
                ok = slot_std >= p.activity_rel * float(np.std(w)) and slot_std >= p.min_motion_std_ms2
            t0 = float(t[sel[c - hop // 2]])
            cad = 1.0 / period if ok else np.nan
            rows.append((float(t[sel[c]]), t0, t0 + hop / fs, cad, r, ok, cad * cad / (2 * fs), bool(stride)))
    return pd.DataFrame(rows, columns=["t_s", "t0_s", "t1_s", "cadence_sps", "periodicity", "periodic",
                                       "cadence_resolution_sps", "stride"])


def test_batched_track_is_the_window_by_window_one_on_a_synthetic_day(rng):
    # walking bouts, standing, a stride-showing stretch and three pieces (two gaps), one too short
    t, x = _steps_signal(1.8, 200.0, rng)
    _, xs = _stride_signal(1.7, 200.0, rng)
    x = np.where((t > 60) & (t < 120), 9.81 + rng.normal(0, 0.02, t.size), x)
    x = np.where(t >= 140, xs, x)
    piece = np.searchsorted([50.0, 50.1, 170.0], t, side="right")
    for p in (CadenceParams(), CadenceParams(max_stride_cadence_sps=2.2, activity_rel=0.0)):
        pd.testing.assert_frame_equal(cadence_track(t, x, FS, piece, p), _track_one_window_at_a_time(t, x, FS, piece, p),
                                      check_exact=True)


@pytest.mark.realdata
def test_batched_track_is_the_window_by_window_one_on_real_walks():
    """Bit for bit on real recordings (a batched complex product rounds differently from one row's:
    autocorrelation multiplies row by row), with dropped packets (IPOL) and an irregular phone clock."""
    import glob
    import os

    from conftest import shared_set

    from pipeline.signal.preprocess import preprocess

    signals = []
    ipol = shared_set("ipol-gait")
    for name in ("1-4", "7-3", "10-1"):  # 7-3 drops packets long enough to split it in two pieces
        d = pd.read_csv(ipol / "GaitData" / f"{name}_lb.txt", sep="\t", skiprows=1)
        t = d["PacketCounter"].to_numpy(float) / 100.0
        keep = np.concatenate([[True], np.diff(t) > 0])
        signals.append(preprocess(t[keep], d[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy()[keep]))
    oxford = shared_set("oxford-step-counter")
    for w in sorted(glob.glob(str(oxford / "walks" / "*_InHand_1")))[:2]:
        a = pd.read_csv(os.path.join(w, "accelerometer.csv.gz"), header=None).to_numpy(float)
        t = a[:, 0] * 1e-9
        keep = np.concatenate([[True], np.diff(t) > 0])
        signals.append(preprocess(t[keep], a[keep, 2:5]))
    assert any(np.unique(pre.piece).size > 1 for pre in signals)  # a recording with gaps is among them
    for pre in signals:
        for p in (CadenceParams(), CadenceParams(max_stride_cadence_sps=2.2)):
            got = cadence_track(pre.t_s, pre.norm, pre.fs_hz, pre.piece, p)
            assert got["periodic"].any()
            pd.testing.assert_frame_equal(got, _track_one_window_at_a_time(pre.t_s, pre.norm, pre.fs_hz, pre.piece, p),
                                          check_exact=True)


def _standing_with_bursts(bursts, rng, duration_s=62.0, cadence=1.8, amp=1.5):
    """Standing (noise only) with bursts [(start, length) s] of periodic motion at ``cadence`` Hz, m/s²."""
    t = np.arange(0, duration_s, 1 / FS)
    x = 9.81 + rng.normal(0, 0.02, t.size)
    for a, length in bursts:
        b = (t >= a) & (t < a + length)
        x = np.where(b, x + amp * np.sin(2 * np.pi * cadence * (t - a)), x)
    return t, x


def test_a_fidget_while_standing_with_no_step_is_not_doubtful(rng):
    """A 1.5 s fidget inside 62 s of standing is periodic for ~3 s once the slots' margins are
    added, and implies ~5 steps; with 0 detected that is no walk (item 3 asks for periodic motion
    of more than min_silent_s with no step), so it is not flagged. Two such bursts of 3.5 s with
    0 detected are periodic for ≥ 5 s in all, each under 5 s: flagged by the disagreement; one
    detected step against the fidget's 5 is flagged as before (the rule needs n = 0)."""
    t, x = _standing_with_bursts([(30.0, 1.5)], rng)
    tr = cadence_track(t, x, FS)
    row = check_counts(tr, np.zeros(0), [("segment", "stand", 0.0, 62.0, 0)]).iloc[0]
    assert row.cadence_steps >= MIN_BOUT_STEPS and 0 < row.periodic_s < CadenceParams().min_silent_s
    assert not row.flagged and row.reason is None
    one = check_counts(tr, np.array([30.0]), [("segment", "stand", 0.0, 62.0, 1)]).iloc[0]
    assert one.flagged and "1 step detected" in one.reason
    t, x = _standing_with_bursts([(10.0, 3.5), (40.0, 3.5)], rng)
    tr = cadence_track(t, x, FS)
    row = check_counts(tr, np.zeros(0), [("segment", "stand", 0.0, 62.0, 0)]).iloc[0]
    assert row.periodic_s >= CadenceParams().min_silent_s and row.silent_periodic_s == 0
    assert row.flagged and "0 steps detected" in row.reason


def test_walking_that_runs_into_a_file_edge_is_told_apart_from_a_walk_between_stands(rng):
    """newuser4 N15: 10 s pieces of one continuous walk each lost about half a step at their edges,
    unflagged. A walk between stands is not flagged; a piece cut out of a walk is, at the edge
    where its first (last) counted step lies more than half a period inside."""
    from pipeline.recording import walking_at_edges

    t, x = _steps_signal(1.8, 28.0, rng)
    stand = np.where((t >= 4) & (t < 24), x, 9.81 + rng.normal(0, 0.02, t.size))
    starts = np.arange(4.0, 24.0 - 0.5, 1 / 1.8)
    tr = cadence_track(t, stand, FS)
    assert walking_at_edges(tr, starts, starts + 1 / 1.8, 0.0, 28.0) == []
    tr = cadence_track(t, x, FS)  # walking from the first sample to the last
    cut = np.arange(0.45, 27.0, 1 / 1.8)  # the first step cut by the file's start, the last one short of its end
    edges = walking_at_edges(tr, cut, cut + 1 / 1.8, 0.0, 28.0)
    assert [e for e, _ in edges] == ["start", "end"]
    assert edges[0][1] == pytest.approx(0.45) and 0.5 / 1.8 < edges[1][1] < 2 / 1.8
    whole = np.arange(0.05, 27.4, 1 / 1.8)
    assert walking_at_edges(tr, whole, whole + 1 / 1.8, 0.0, 28.0) == []


def test_handling_at_a_file_edge_before_a_walk_that_starts_standing_is_not_a_cut_walk(rng):
    """newuser6 M0: IPOL trials start and end standing, with 2 s of handling (the sensor picked
    up) at the file's very edge, periodic to the cadence track; the walk's first step is 5 s in.
    That edge is not a walk cut by the file (and the warning names the gap where it is one)."""
    from pipeline.recording import edge_warning, walking_at_edges

    t, x = _steps_signal(1.8, 30.0, rng)
    quiet = 9.81 + rng.normal(0, 0.02, t.size)
    sig = np.where(((t >= 7) & (t < 23)) | (t < 2.0) | (t >= 28.0), x, quiet)
    starts = np.arange(7.0, 23.0 - 0.5, 1 / 1.8)
    tr = cadence_track(t, sig, FS)
    assert tr["periodic"].iloc[0] and tr["periodic"].iloc[-1]  # the handling reads periodic
    assert walking_at_edges(tr, starts, starts + 1 / 1.8, 0.0, 30.0) == []
    msg = edge_warning([("start", 0.45), ("end", 0.61)])
    assert "start (its first counted step begins 0.45 s from it) and end (its last counted step ends 0.61 s" in msg


def test_a_labelled_walking_bout_implies_its_cadence_over_its_whole_span(rng):
    """A reference bout (segment labelled walking) of 12 s at 1.5 steps/s whose middle 4 s are
    irregular (a turn: steps of varying length, not periodic to the estimate): its periodic time
    alone implies about two thirds of its 18 steps, so the exact count was flagged; the label says
    the whole span is walking, and cadence × span implies the 18."""
    t = np.arange(0, 20, 1 / FS)
    x = 9.81 + rng.normal(0, 0.02, t.size)
    walk = (t >= 4) & (t < 16)
    x = np.where(walk, 9.81 + 2.0 * np.sin(2 * np.pi * 1.5 * t), x)
    turn = (t >= 8) & (t < 12)
    x = np.where(turn, 9.81 + rng.normal(0, 1.2, t.size), x)
    tr = cadence_track(t, x, FS)
    starts = np.arange(4.0, 16.0, 1 / 1.5)
    plain = check_counts(tr, starts, [("segment", "wb", 4.0, 16.0, 18)]).iloc[0]
    assert plain.periodic_s < 10.0 and plain.cadence_steps < 15  # the turn is not periodic to the estimate
    labelled = check_counts(tr, starts, [("segment", "wb", 4.0, 16.0, 18, True)]).iloc[0]
    assert labelled.cadence_steps == pytest.approx(18, abs=1.0)
    assert labelled.cadence_sps == pytest.approx(1.5, rel=0.05)
    assert not labelled.flagged
    short = check_counts(tr, starts[:12], [("segment", "wb", 4.0, 16.0, 12, True)]).iloc[0]
    assert short.flagged and "labelled walking" in short.reason  # a third missed is still doubtful


def test_a_span_labelled_still_implies_no_steps_from_its_periodic_motion(rng):
    """newuser6 M7: ST HAR recordings labelled stationary, with periodic gestures, read "0 steps
    detected, the cadence implies 13". In a span labelled a still mode nothing is implied; steps
    detected there against the label are flagged."""
    t, x = _steps_signal(1.8, 30.0, rng)
    tr = cadence_track(t, x, FS)
    rows = check_counts(tr, np.zeros(0), [("recording", "all", 0.0, 30.0, 0, False, "stationary")])
    r = rows.iloc[0]
    assert not r.flagged and r.reason is None and np.isnan(r.cadence_steps) and r.periodic_s > 20
    starts = np.arange(1.0, 6.0, 1 / 1.8)
    r = check_counts(tr, starts, [("segment", "s", 0.0, 30.0, starts.size, False, "stationary")]).iloc[0]
    assert r.flagged and "9 steps detected where the manifest says 'stationary'" in r.reason
    r = check_counts(tr, np.zeros(0), [("recording", "all", 0.0, 30.0, 0)]).iloc[0]
    assert r.flagged and "implies" in r.reason  # unlabelled: the same motion is a doubtful 0
