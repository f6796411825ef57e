"""Tests of pipeline.signal.heading: eq. 17-19 by hand, tilt, bias removal, real IPOL walks."""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_set
from helpers import closure_stage

from pipeline.errors import DataError
from pipeline.signal.heading import (
    HeadingParams,
    gyro_bias,
    integrate_heading,
    propagate,
    stationary_mask,
    step_headings,
    step_mean_heading,
    vertical_rate,
)

G = 9.80665


def test_integrate_heading_eq17_by_hand():
    t = np.array([0.0, 0.1, 0.2, 0.4])  # one gap of 0.2 s
    w = np.array([5.0, 1.0, 2.0, 3.0])
    # ψ0 = 1; ψ1 = 1 + 1*0.1; ψ2 = 1.1 + 2*0.1; ψ3 = 1.3 + 3*0.2
    np.testing.assert_allclose(integrate_heading(t, w, 1.0, "rectangle"), [1.0, 1.1, 1.3, 1.9])
    # trapezoid: 1 + 0.3 + 0.15 + 0.5
    np.testing.assert_allclose(integrate_heading(t, w, 1.0, "trapezoid"), [1.0, 1.3, 1.45, 1.95])
    with pytest.raises(DataError):
        integrate_heading(np.array([0.0, 0.1, 0.1]), np.zeros(3))
    with pytest.raises(ValueError):
        integrate_heading(t, w, 0.0, "simpson")


def test_step_mean_heading_eq18_by_hand():
    t = np.arange(10) * 0.1
    psi = np.arange(10, dtype=float)
    # step [0.0, 0.3) -> samples 0,1,2 -> mean 1 ; [0.3, 0.75) -> 3..7 -> 5 ; a step inside no sample
    out = step_mean_heading(t, psi, np.array([0.0, 0.3, 0.71]), np.array([0.3, 0.75, 0.72]))
    np.testing.assert_allclose(out[:2], [1.0, 5.0])
    np.testing.assert_allclose(out[2], 7.15)  # interpolated at the mid time 0.715 s
    with pytest.raises(DataError):
        step_mean_heading(t, psi, np.array([0.5]), np.array([0.4]))


def test_propagate_eq19_by_hand():
    x, y = propagate(np.array([1.0, 2.0, 1.0]), np.array([0.0, np.pi / 2, np.pi]), 10.0, -1.0)
    np.testing.assert_allclose(x, [11.0, 11.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(y, [-1.0, 1.0, 1.0], atol=1e-12)
    with pytest.raises(ValueError):
        propagate(np.ones(2), np.ones(3))


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _tilted_unit(tilt_deg: float, fs: float = 100.0, seconds: float = 20.0, rng=None):
    """A unit tilted by tilt_deg turning left at a known yaw rate profile, plus walking noise."""
    t = np.arange(int(seconds * fs)) / fs
    yaw_rate = np.where((t > 5) & (t < 7), np.pi / 2 * (1 - np.cos(2 * np.pi * (t - 5) / 2)), 0.0)  # ∫ = π
    r_sb = _rot(np.array([1.0, 0.3, 0.0]), np.radians(tilt_deg))  # sensor axes in the level frame
    up_s = r_sb.T @ np.array([0.0, 0.0, 1.0])  # up expressed in the sensor frame (fixed tilt)
    gyro = np.outer(yaw_rate, up_s)
    acc = np.outer(np.full(t.size, G), up_s)
    if rng is not None:  # walking accelerations (step frequency) that the low-pass must ignore
        acc += 1.5 * np.sin(2 * np.pi * 2.0 * t)[:, None] * (r_sb.T @ np.array([0.3, 0.1, 1.0]))
    return t, acc, gyro, yaw_rate


def test_vertical_rate_tilted_unit_recovers_yaw(rng):
    t, acc, gyro, yaw_rate = _tilted_unit(35.0, rng=rng)
    w = vertical_rate(acc, gyro, 100.0)
    np.testing.assert_allclose(w, yaw_rate, atol=0.02 * np.pi)
    psi = integrate_heading(t, w, 0.0, "trapezoid")
    assert psi[-1] == pytest.approx(np.pi, abs=np.radians(1.0))
    # the z gyro alone would see cos(35°) of the turn: the projection is what fixes it
    assert integrate_heading(t, gyro[:, 2], 0.0)[-1] == pytest.approx(np.pi * np.cos(np.radians(35)), rel=1e-3)


def test_sign_convention_left_turn_positive():
    t, acc, gyro, _ = _tilted_unit(0.0)
    w = vertical_rate(acc, gyro, 100.0)
    assert integrate_heading(t, w)[-1] > 3.0  # CCW seen from above = ψ increases


def test_stationary_bias_removed_and_interpolated(rng):
    fs = 100.0
    t = np.arange(int(40 * fs)) / fs
    moving = (t > 5) & (t < 35)
    bias = np.column_stack([0.01 + 0.0005 * t, -0.02 + 0 * t, 0.005 + 0.0002 * t])  # slowly drifting
    acc = np.tile([0.0, 0.0, G], (t.size, 1)) + 0.01 * rng.standard_normal((t.size, 3))
    acc[moving, 2] += 2.0 * np.sin(2 * np.pi * 2 * t[moving])
    gyro = bias + 0.002 * rng.standard_normal((t.size, 3))
    gyro[moving, 0] += 0.3 * np.sin(2 * np.pi * 1 * t[moving])  # sway while walking
    mask = stationary_mask(acc, gyro, fs)
    assert mask[(t > 0.5) & (t < 4.5)].all() and mask[(t > 35.5) & (t < 39.5)].all()
    assert not mask[(t > 6) & (t < 34)].any()
    b, n_int = gyro_bias(t, gyro, mask, fs)
    assert n_int == 2
    # linear bias drift is recovered between the intervals to a small fraction of its change
    mid = (t > 10) & (t < 30)
    np.testing.assert_allclose(b[mid], bias[mid], atol=2e-3)
    ts = np.arange(6, 34, 0.5)
    res = step_headings(t, acc, gyro, fs, ts, ts + 0.5, 0.0)
    assert abs(res.heading_rad[-1]) < np.radians(1.0)  # no true rotation: heading stays ~0
    uncorrected = step_headings(t, acc, gyro, fs, ts, ts + 0.5, 0.0, HeadingParams(bias_mode="none"))
    assert abs(uncorrected.heading_rad[-1]) > np.radians(10.0)
    assert res.n_stationary_intervals == 2 and 0.15 < res.stationary_fraction < 0.3


def test_no_stationary_interval_warns_and_no_gyro_fails(rng):
    fs = 100.0
    t = np.arange(1000) / fs
    acc = np.tile([0.0, 0.0, G], (t.size, 1)) + 1.0 * np.sin(2 * np.pi * 2 * t)[:, None]
    gyro = 0.2 * np.sin(2 * np.pi * t)[:, None] * np.ones(3)
    res = step_headings(t, acc, gyro, fs, np.array([1.0]), np.array([2.0]))
    assert res.warnings and "no stationary" in res.warnings[0]
    with pytest.raises(DataError, match="no gyro"):
        step_headings(t, acc, None, fs, np.array([1.0]), np.array([2.0]))
    with pytest.raises(ValueError):
        HeadingParams(bias_mode="magic")


def test_closure_and_turn_by_hand():
    """sql/080: closure = |end − start| / distance; turn = the median heading of the last ⌊n/4⌋ steps
    (at least one) minus that of the first ⌊n/4⌋."""
    h = np.array([0.0] * 4 + [np.pi] * 4)
    row = closure_stage(h)
    assert row["closure_rel"] == pytest.approx(0.0, abs=1e-12) and row["turn_deg"] == pytest.approx(180.0)
    row = closure_stage(h + np.concatenate([np.zeros(4), np.full(4, 0.1)]))
    assert row["closure_rel"] == pytest.approx(2 * np.sin(0.05) * 4 / 8, rel=1e-9)  # two legs 0.1 rad apart
    # the median: 12 steps, quarters of 3; one step of the turn inside the last quarter moves no median
    h = np.array([0.0, 0.0, 0.0] + [0.0] * 3 + [np.pi] * 3 + [np.pi, np.pi, np.pi / 2])
    assert closure_stage(h)["turn_deg"] == pytest.approx(180.0)
    # ⌊11/4⌋ = 2 steps at each end: the third step from each end is outside them
    h = np.array([0.0, 0.2, 1.0] + [1.5] * 5 + [2.0, np.pi, np.pi + 0.2])
    assert closure_stage(h)["turn_deg"] == pytest.approx(np.degrees(np.pi + 0.1 - 0.1))
    assert closure_stage(np.array([0.3]))["turn_deg"] == pytest.approx(0.0)  # one step: the same step at both ends


@pytest.mark.realdata
@pytest.mark.slow
def test_ipol_walks_turn_and_closure():
    """Median U-turn within ±5° of 180° on IPOL walks (reference steps, fixed step length)."""
    root = shared_set("ipol-gait") / "GaitData"
    files = sorted(root.glob("*_lb.txt"))[::6]  # a subset keeps the test quick
    turns, closures = [], []
    for f in files:
        data = np.loadtxt(f, delimiter="\t", skiprows=2, usecols=range(7))
        data = data[np.concatenate([[True], np.diff(data[:, 0]) > 0])]
        t = data[:, 0] / 100.0
        meta = json.loads(f.with_name(f.name.replace("_lb.txt", ".json")).read_text())
        t0, t1 = meta["TrialBoundaries"]
        ev = sorted(e for e in meta["LeftFootEvents"] + meta["RightFootEvents"] if t0 <= e[0] < t1)
        ts = np.array([e[0] for e in ev], float) / 100
        te = np.append(ts[1:], ev[-1][1] / 100)
        res = step_headings(t, data[:, 1:4], data[:, 4:7], 100.0, ts, te, 0.0)
        row = closure_stage(res.heading_rad, np.full(ts.size, 20.0 / ts.size), 20.0)
        turns.append(row["turn_deg"])
        closures.append(row["closure_rel"])
    assert abs(np.median(np.abs(turns)) - 180.0) < 5.0
    assert np.median(closures) < 0.10  # fixed step length; ~5 % median over all trials


# ----------------------------------------------------------------- a known U-turn under each cause


def _rot_x(a: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) about x by the angles a [rad]."""
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    r[..., 0, 0] = 1.0
    r[..., 1, 1], r[..., 1, 2], r[..., 2, 1], r[..., 2, 2] = c, -s, s, c
    return r


def _u_turn(speed_m_s=1.0, lean_deg=0.0, mount_pitch_deg=0.0, bias=(0.0, 0.0, 0.0), after_rotation_deg=0.0,
            gap=None, fs=100.0):
    """Stand 4 s, walk 8 s, a 180° left turn in 2 s, walk 8 s, stand 4 s: (t, acc, gyro, step starts, ends).

    The body frame: x forward, y left, z up when upright. During the turn the body accelerates toward
    the centre by v·ω (centripetal) and rolls into the turn by lean_deg·ω/ω_max; the sensor is
    mounted pitched by mount_pitch_deg (the lower back: its axes are not the body's); a constant
    gyro bias [rad/s] is added; after_rotation_deg of slow rotation happens during the last stand;
    ``gap`` = (t0, t1) drops the samples in between.
    """
    t = np.arange(0, 26.0, 1 / fs)
    yaw_rate = np.where(np.abs(t - 13.0) < 1.0, np.pi / 2 * (1 + np.cos(np.pi * (t - 13.0))), 0.0)
    yaw_rate = yaw_rate + np.where((t > 23.0) & (t < 25.0), np.radians(after_rotation_deg) / 2.0, 0.0)
    walking = (t > 4) & (t < 22)
    roll = np.radians(lean_deg) * yaw_rate / np.pi
    roll_rate = np.gradient(roll, t)
    level = np.column_stack([np.zeros_like(t), np.where(walking, speed_m_s * yaw_rate, 0.0),
                             G + np.where(walking, 1.5 * np.sin(2 * np.pi * 1.8 * (t - 4)), 0.0)])
    r = _rot_x(roll)                                        # body = R(roll)^T · level
    acc = np.einsum("nji,nj->ni", r, level)
    gyro = np.einsum("nji,nj->ni", r, np.column_stack([np.zeros_like(t), np.zeros_like(t), yaw_rate]))
    gyro[:, 0] += roll_rate
    p = np.radians(mount_pitch_deg)
    mount = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    acc, gyro = acc @ mount, gyro @ mount + np.asarray(bias)
    keep = np.ones(t.size, bool) if gap is None else ~((t >= gap[0]) & (t < gap[1]))
    starts = np.arange(4.0, 22.0, 1 / 1.8)
    return t[keep], acc[keep], gyro[keep], starts[:-1], starts[1:]


def _turn_deg(walk, **params) -> tuple[float, tuple]:
    t, acc, gyro, ts, te = walk
    res = step_headings(t, acc, gyro, 100.0, ts, te, 0.0, HeadingParams(**params))
    return float(closure_stage(res.heading_rad)["turn_deg"]), res.warnings


def test_turn_centripetal_and_lean_gyro_aided_up():
    # cause: tilt of the estimated vertical in the turn. The low-passed accelerometer leans toward the
    # turn's centre (v·ω) and lags the trunk's roll: the projected rate reads the turn short.
    walk = _u_turn(speed_m_s=1.2, lean_deg=15.0, mount_pitch_deg=70.0)
    lowpass, _ = _turn_deg(walk, up_estimate="lowpass")
    gyro_up, _ = _turn_deg(walk, up_estimate="gyro")
    assert lowpass < 178.5                              # the cause, measured
    assert gyro_up == pytest.approx(180.0, abs=0.5)     # the fix: the gyro keeps the vertical
    # centripetal acceleration alone
    walk = _u_turn(speed_m_s=1.2)
    assert _turn_deg(walk, up_estimate="lowpass")[0] < 177.5
    assert _turn_deg(walk, up_estimate="gyro")[0] == pytest.approx(180.0, abs=0.2)
    # a longer low-pass of the accelerometer dilutes the centripetal pull, a shorter one reads shorter
    assert _turn_deg(walk, gravity_lowpass_hz=1.0)[0] < _turn_deg(walk, gravity_lowpass_hz=0.3)[0] \
        < _turn_deg(walk, gravity_lowpass_hz=0.1)[0]


def test_turn_mount_tilt_uses_the_vertical_not_the_sensor_axis():
    # cause: the lower-back sensor's z axis is not vertical; its z rate alone reads 180°·cos(tilt)
    walk = _u_turn(speed_m_s=0.0, mount_pitch_deg=80.0)
    t, _, gyro, _, _ = walk
    assert np.degrees(integrate_heading(t, gyro[:, 2])[-1]) == pytest.approx(180.0 * np.cos(np.radians(80.0)), abs=0.5)
    for up in ("gyro", "lowpass"):
        assert _turn_deg(walk, up_estimate=up)[0] == pytest.approx(180.0, abs=0.2)


def test_turn_with_gyro_bias_removed_on_the_stands():
    # cause: gyro bias. A constant bias is measured on both stands and removed: the turn stays 180°
    walk = _u_turn(speed_m_s=0.0, bias=(0.004, -0.003, 0.01))
    assert _turn_deg(walk, bias_mode="none")[0] > 182.0
    for mode in ("interpolate", "mean"):
        assert _turn_deg(walk, bias_mode=mode)[0] == pytest.approx(180.0, abs=0.2)


def test_turn_with_a_rotation_during_a_stand_is_misread_by_the_bias():
    # cause: a stand that is not still (the subject turns slowly after stopping) passes the stillness
    # test and its mean rate is taken for bias. Interpolated across the walk, it shortens the turn.
    walk = _u_turn(speed_m_s=0.0, after_rotation_deg=4.0)
    interp, _ = _turn_deg(walk, bias_mode="interpolate")
    first, _ = _turn_deg(walk, bias_mode="first")
    assert interp < 178.0
    assert first == pytest.approx(180.0, abs=0.2)


def test_turn_with_gyro_low_pass_keeps_its_angle():
    # cause examined: a low-pass on the gyro (e.g. the 25 Hz preprocessed signal) spreads the rate in
    # time but keeps its integral: the turn between the legs is unchanged
    from scipy import signal as sps

    t, acc, gyro, ts, te = _u_turn(speed_m_s=0.0)
    sos = sps.butter(4, 2.0 / 50.0, output="sos")
    low = sps.sosfiltfilt(sos, gyro, axis=0)
    assert _turn_deg((t, acc, low, ts, te))[0] == pytest.approx(180.0, abs=0.2)


def test_turn_with_dropped_packets_is_warned():
    # cause: a gap at the turn's peak is bridged linearly and the turn reads short; short gaps (as in
    # IPOL, ≤ 0.1 s) cost little, a long one inside the turn is reported
    short, warn = _turn_deg(_u_turn(speed_m_s=0.0, gap=(12.95, 13.05)))
    assert short == pytest.approx(180.0, abs=0.2) and not warn
    long_gap, warn = _turn_deg(_u_turn(speed_m_s=0.0, gap=(12.7, 13.3)))
    assert long_gap < 170.0
    assert any("inside a turn" in w and "12.69 s" in w for w in warn)


def test_steps_after_a_gap_with_an_unknown_heading_carry_its_length():
    """The gap of the turn above, a gap that removes the whole turn (12–15 s: 'may read short' but it
    reads anything), and a 1.5 s gap on a straight leg: each is marked on the step after it; a
    short IPOL-like gap is not."""
    for gap, marked in (((12.7, 13.3), True), ((12.0, 15.0), True), ((6.0, 7.5), True), ((12.95, 13.05), False)):
        t, acc, gyro, ts, te = _u_turn(speed_m_s=0.0, gap=gap)
        res = step_headings(t, acc, gyro, 100.0, ts, te, 0.0, HeadingParams())
        assert res.gap_s is not None and res.gap_s.shape == ts.shape
        k = int(np.searchsorted(ts, gap[0], side="right"))
        assert (np.isfinite(res.gap_s).sum() == 1 and res.gap_s[k] == pytest.approx(gap[1] - gap[0], abs=0.02)) \
            == marked
        if not marked:
            assert np.isnan(res.gap_s).all()
        else:
            assert any("the heading across them is unknown" in w and "no closure or turn" in w for w in res.warnings)


def test_long_recordings_in_blocks_agree_with_one_pass(monkeypatch, rng):
    """Bounded memory: step_headings runs its filters and windows in blocks with 30 s margins on a
    long recording (float32 samples, as ingest gives them); the headings equal one pass over it."""
    import pipeline.signal.heading as hd
    from pipeline.synthetic import synthetic_session

    w = synthetic_session([("stationary", 60.0), ("walking", 300), ("stationary", 30.0), ("walking", 200)],
                          seed=5)
    t, acc, gyro = w["t_s"], w["acc"].astype(np.float32), w["gyro"].astype(np.float32)
    ts = np.arange(70.0, t[-1] - 5, 0.55)
    whole = step_headings(t, acc, gyro, 100.0, ts, ts + 0.5, 0.3)
    monkeypatch.setattr(hd, "_BLOCK", 1 << 13)  # 82 s at 100 Hz: several blocks
    blocks = step_headings(t, acc, gyro, 100.0, ts, ts + 0.5, 0.3)
    assert t.size > 4 * (1 << 13)
    np.testing.assert_allclose(blocks.omega_rad_s, whole.omega_rad_s, rtol=0, atol=1e-10)
    np.testing.assert_allclose(blocks.heading_rad, whole.heading_rad, rtol=0, atol=1e-9)
    assert blocks.n_stationary_intervals == whole.n_stationary_intervals
    assert blocks.stationary_fraction == whole.stationary_fraction
    assert abs(blocks.bias_vertical_rad_s - whole.bias_vertical_rad_s) < 1e-12
    assert abs(blocks.tilt_deg - whole.tilt_deg) < 1e-9


def test_the_heading_is_held_across_a_gap_too_long_to_bridge():
    """newuser5 N14: a 2 s hole in a straight walk, where the trunk's yaw oscillates at ±0.45 rad/s,
    bent the track by 52°: eq. 17 took the rate after the hole × 2 s. Across a gap of unknown_gap_s
    or more the heading is held (rectangle and trapezoid); shorter gaps are bridged as before."""
    from pipeline.signal.heading import integrate_heading

    t = np.concatenate([np.arange(0, 8, 0.01), np.arange(10, 14, 0.01)])  # 8–10 s lost
    omega = 0.45 * np.sin(2 * np.pi * 0.9 * t + 1.2)  # the yaw of each stride, no turn
    for method in ("rectangle", "trapezoid"):
        bridged = integrate_heading(t, omega, method=method)
        held = integrate_heading(t, omega, method=method, hold_gap_s=1.0)
        k = int(np.searchsorted(t, 10.0))
        jump_b, jump_h = bridged[k] - bridged[k - 1], held[k] - held[k - 1]
        assert abs(jump_b) > 0.3 and jump_h == 0.0
        assert np.ptp(held) < 0.3 < np.ptp(bridged)  # straight, within the strides' own yaw
        np.testing.assert_array_equal(integrate_heading(t, omega, method=method, hold_gap_s=3.0), bridged)
