"""Synthetic walks with ground truth (for `pdr-batch simulate walks DIR` and the tests).

A walk is: ``standing_s`` of standing, ``n_steps`` steps, ``standing_s`` of standing. Each step k
of duration T_k = 1/f_k adds to the vertical (world up) acceleration one period of a sine,
a_up(t) = (A_k / 2)·sin(2π (t − t_s(k)) / T_k), starting at t_s(k) with an upward crossing of g,
so the chapter's g-crossing detector (3.1) finds t_s(k) as the step start. The peak-to-peak
amplitude A_k is tied to the step length by the chosen step-length model with pattern p5
(eq. 11, 13): Δs_k = K · A_k^q, i.e. A_k = (Δs_k / K)^(1/q); with no forward component the norm is
g + a_up, so p5 = A_k and K is recoverable by eq. 14. An optional forward acceleration
(trunk-like, a quarter period out of phase) makes the signal more realistic and p5 approximate.

The body (sensor) frame is the world frame turned by a constant tilt (roll, pitch) and by the
heading ψ(t), which changes during an optional turn in the middle of the walk (a smooth yaw-rate
bump); the gyro measures that yaw rate in the body frame. A sensor scale factor and local gravity
other than 9.80665 m/s² can be set to exercise the crossing-level calibration.

A *session* (`synthetic_session`) strings bouts of standing, walking and running together in one
recording without labels, so that the classifier has to find the walking (4.4) before PDR.

`synthetic_walk` and `synthetic_session` are pure numpy; `write_walks_folder` writes a data
folder (raw CSVs + manifest).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.units import G0


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _white_noise(rng, acc, gyro, acc_std: float, gyro_std: float):
    """acc (m/s²) and gyro (rad/s), (n, 3) each, plus white noise of those standard deviations
    per axis (acc drawn first, as every caller's seed expects)."""
    if acc_std > 0:
        acc = acc + rng.normal(0.0, acc_std, acc.shape)
    if gyro_std > 0:
        gyro = gyro + rng.normal(0.0, gyro_std, gyro.shape)
    return acc, gyro


def synthetic_walk(
    n_steps: int = 40,
    step_freq_hz: float | np.ndarray = 1.8,
    step_lengths_m: float | np.ndarray = 0.7,
    fs_hz: float = 100.0,
    noise_std: float = 0.0,
    seed: int = 0,
    tilt_rad: tuple[float, float] = (0.0, 0.0),
    turn_deg: float = 0.0,
    turn_duration_s: float = 2.0,
    standing_s: float = 3.0,
    model_K: float = 0.5,
    model_q: float = 0.25,
    forward_ratio: float = 0.0,
    g_ms2: float = G0,
    acc_scale: float = 1.0,
    gyro_noise_std: float = 0.0,
    t0_s: float = 0.0,
) -> dict:
    """One synthetic walk with known step starts and step lengths.

    Parameters
    ----------
    n_steps : number of steps
    step_freq_hz : step frequency, Hz (scalar or one per step)
    step_lengths_m : step length Δs, m (scalar or one per step)
    fs_hz : sampling rate, Hz
    noise_std : white noise added to each acceleration axis, m/s²
    seed : seed of the noise generator
    tilt_rad : constant (roll, pitch) of the sensor, rad
    turn_deg : heading change of a turn centred in the middle of the walk, degrees
    turn_duration_s : duration of the turn, s
    standing_s : standing time before and after the walk, s
    model_K, model_q : the step-length model Δs = K·p5^q tying amplitude to length (eq. 13)
    forward_ratio : forward acceleration amplitude as a fraction of the vertical one
    g_ms2 : local gravity, m/s²
    acc_scale : accelerometer scale factor (1 = perfect)
    gyro_noise_std : white noise added to each gyro axis, rad/s
    t0_s : time of the first sample, s

    Returns
    -------
    dict with t_s (n,) s; acc (n, 3) m/s² (body frame, incl. gravity); gyro (n, 3) rad/s;
    step_starts_s (n_steps,) s; step_lengths_m (n_steps,) m; step_amplitudes_ms2 (n_steps,)
    peak-to-peak vertical amplitude (p5 when forward_ratio = 0), m/s²; walked_distance_m;
    true_steps; walk_start_s, walk_end_s (s); heading_rad (n,); model_K; model_q.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    if fs_hz <= 0 or model_K <= 0 or model_q <= 0:
        raise ValueError("fs_hz, model_K and model_q must be > 0")
    freq = np.broadcast_to(np.asarray(step_freq_hz, float), (n_steps,)).copy()
    lengths = np.broadcast_to(np.asarray(step_lengths_m, float), (n_steps,)).copy()
    if np.any(freq <= 0) or np.any(lengths <= 0):
        raise ValueError("step frequencies and lengths must be > 0")
    amps = (lengths / model_K) ** (1.0 / model_q)  # eq. 13 inverted: A = (Δs / K)^(1/q)
    if np.any(amps / 2 >= g_ms2):
        raise ValueError("step lengths imply an amplitude above 2 g; lower them or raise model_K")
    durations = 1.0 / freq
    starts = t0_s + standing_s + np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    walk_end = starts[-1] + durations[-1]
    t_end = walk_end + standing_s
    n = int(np.floor((t_end - t0_s) * fs_hz)) + 1
    t = t0_s + np.arange(n) / fs_hz

    up = np.zeros(n)
    fwd = np.zeros(n)
    k = np.searchsorted(starts, t, side="right") - 1
    inside = (k >= 0) & (t < walk_end)
    kk = k[inside]
    phase = 2 * np.pi * (t[inside] - starts[kk]) / durations[kk]
    up[inside] = amps[kk] / 2 * np.sin(phase)
    fwd[inside] = forward_ratio * amps[kk] / 2 * np.cos(phase)

    # heading: a raised-cosine yaw-rate bump centred in the walk
    heading = np.zeros(n)
    yaw_rate = np.zeros(n)
    if turn_deg != 0:
        tc = (starts[0] + walk_end) / 2
        d = turn_duration_s
        in_turn = np.abs(t - tc) < d / 2
        total = np.deg2rad(turn_deg)
        yaw_rate[in_turn] = total / d * (1 + np.cos(2 * np.pi * (t[in_turn] - tc) / d))
        heading = np.cumsum(yaw_rate) / fs_hz
    # world-frame specific force: gravity reaction up plus the step accelerations
    world = np.column_stack([fwd * np.cos(heading), fwd * np.sin(heading), g_ms2 + up])
    R_tilt = _rot_y(tilt_rad[1]) @ _rot_x(tilt_rad[0])
    acc = np.empty((n, 3))
    gyro = np.empty((n, 3))
    for i0 in range(0, n, 100000):  # chunks keep memory bounded
        sl = slice(i0, min(n, i0 + 100000))
        c, s = np.cos(heading[sl]), np.sin(heading[sl])
        # body = R_tilt^T · R_yaw^T · world
        bx = c * world[sl, 0] + s * world[sl, 1]
        by = -s * world[sl, 0] + c * world[sl, 1]
        b = np.column_stack([bx, by, world[sl, 2]])
        acc[sl] = b @ R_tilt  # (R_tilt^T b^T)^T = b R_tilt
        gyro[sl] = np.column_stack([np.zeros(sl.stop - sl.start), np.zeros(sl.stop - sl.start), yaw_rate[sl]]) @ R_tilt
    acc, gyro = _white_noise(np.random.default_rng(seed), acc_scale * acc, gyro, noise_std, gyro_noise_std)
    return {
        "t_s": t,
        "acc": acc,
        "gyro": gyro,
        "step_starts_s": starts,
        "step_lengths_m": lengths,
        "step_amplitudes_ms2": amps,
        "walked_distance_m": float(lengths.sum()),
        "true_steps": int(n_steps),
        "walk_start_s": float(starts[0]),
        "walk_end_s": float(walk_end),
        "heading_rad": heading,
        "model_K": float(model_K),
        "model_q": float(model_q),
    }


#: mode -> (cadence, Hz; step length, m) of the bouts of a synthetic session. The running step
#: length with the default model (K = 0.5, q = 1/4) means a peak-to-peak amplitude of ~10 m/s².
BOUT_GAITS = {"walking": (1.8, 0.70), "running": (2.7, 0.90)}


def synthetic_session(
    bouts,
    fs_hz: float = 100.0,
    noise_std: float = 0.05,
    seed: int = 0,
    tilt_rad: tuple[float, float] = (0.1, -0.05),
    model_K: float = 0.5,
    model_q: float = 0.25,
    forward_ratio: float = 0.25,
    gyro_noise_std: float = 0.002,
) -> dict:
    """One recording made of bouts of standing, walking and running, with the truth of each bout.

    Parameters
    ----------
    bouts : sequence of (mode, amount): ``("stationary", seconds)``, ``("walking", n_steps)`` or
        ``("running", n_steps)``; cadence and step length of a gait bout from ``BOUT_GAITS`` with
        a 2 % / 3 % step-to-step spread. The sensor keeps one tilt; the heading does not change.
    fs_hz : sampling rate, Hz
    noise_std : white noise on each acceleration axis, m/s²
    seed : seed of every random choice
    tilt_rad : constant (roll, pitch) of the sensor, rad
    model_K, model_q, forward_ratio : see :func:`synthetic_walk`
    gyro_noise_std : white noise on each gyro axis, rad/s

    Returns
    -------
    dict with t_s (n,) s; acc (n, 3) m/s²; gyro (n, 3) rad/s; bouts (DataFrame: mode, start_s,
    end_s (s), n_steps, distance_m (m)); step_starts_s (m,) s; step_modes (m,) the bout mode of
    each step; step_lengths_m (m,) m.
    """
    rng = np.random.default_rng(seed)
    t0 = 0.0
    ts, accs, gyros, rows, starts, modes, lengths = [], [], [], [], [], [], []
    R_tilt = _rot_y(tilt_rad[1]) @ _rot_x(tilt_rad[0])
    for mode, amount in bouts:
        if mode == "stationary":
            n = int(round(float(amount) * fs_hz))
            if n < 1:
                raise ValueError(f"a stationary bout needs a positive duration, got {amount!r}")
            t = t0 + np.arange(n) / fs_hz
            acc = np.tile(np.array([0.0, 0.0, G0]) @ R_tilt, (n, 1))
            gyro = np.zeros((n, 3))
            end = t0 + n / fs_hz
            rows.append((mode, t0, end, 0, 0.0))
        elif mode in BOUT_GAITS:
            cadence, length = BOUT_GAITS[mode]
            k = int(amount)
            lens = length * (1 + 0.03 * rng.standard_normal(k))
            w = synthetic_walk(n_steps=k, step_freq_hz=cadence * (1 + 0.02 * rng.standard_normal(k)),
                               step_lengths_m=lens, fs_hz=fs_hz, tilt_rad=tilt_rad, standing_s=0.0,
                               model_K=model_K, model_q=model_q, forward_ratio=forward_ratio, t0_s=t0)
            end = w["walk_end_s"]
            keep = w["t_s"] < end  # half-open bouts: the next one starts at `end`
            t, acc, gyro = w["t_s"][keep], w["acc"][keep], w["gyro"][keep]
            rows.append((mode, t0, end, k, float(lens.sum())))
            starts.append(w["step_starts_s"])
            modes += [mode] * k
            lengths.append(lens)
        else:
            raise ValueError(f"bout mode must be 'stationary' or one of {sorted(BOUT_GAITS)}, got {mode!r}")
        ts.append(t)
        accs.append(acc)
        gyros.append(gyro)
        t0 = end
    if not ts:
        raise ValueError("a session needs at least one bout")
    acc, gyro = _white_noise(rng, np.concatenate(accs), np.concatenate(gyros), noise_std, gyro_noise_std)
    return {
        "t_s": np.concatenate(ts),
        "acc": acc,
        "gyro": gyro,
        "bouts": pd.DataFrame(rows, columns=["mode", "start_s", "end_s", "n_steps", "distance_m"]),
        "step_starts_s": np.concatenate(starts) if starts else np.zeros(0),
        "step_modes": np.array(modes, dtype=object),
        "step_lengths_m": np.concatenate(lengths) if lengths else np.zeros(0),
    }


def _imu_frame(t, acc, gyro) -> pd.DataFrame:
    return pd.DataFrame({"t_s": t, "ax": acc[:, 0], "ay": acc[:, 1], "az": acc[:, 2],
                         "gx": gyro[:, 0], "gy": gyro[:, 1], "gz": gyro[:, 2]})


RECORDING_COLUMNS = (
    "recording_id", "path", "time_column", "time_unit", "acc_columns", "acc_unit", "gyro_columns",
    "gyro_unit", "subject", "placement", "activity", "walked_distance_m", "true_steps",
    "calibration_group", "purpose",
)


def write_walks_folder(
    out_dir,
    n_walks: int = 6,
    seed: int = 0,
    n_subjects: int = 2,
    fs_hz: float = 100.0,
    noise_std: float = 0.05,
    model_K: float = 0.5,
    model_q: float = 0.25,
    forward_ratio: float = 0.25,
    standing_s: float = 3.0,
    n_runs: int = 0,
    n_sessions: int = 0,
) -> dict:
    """Write a data folder of synthetic walks with ground truth.

    Writes ``walks/<id>.csv`` (header ``t_s,ax,ay,az,gx,gy,gz``; s, m/s², rad/s),
    ``recordings.csv`` (DESIGN §2 columns), ``segments.csv`` (standing before, walk, standing
    after; the walk segment carries walked_distance_m, true_steps and returns_to_start: yes for the
    walks with the 180° turn, no for the straight ones) and ``events.csv`` (the true
    step starts, kind ``step``). Each walk has its own speed (step length 0.55–0.85 m, cadence
    rising with it), tilt and, for every other walk, a 180° turn in the middle.

    Parameters
    ----------
    out_dir : folder to write (created)
    n_walks, seed, n_subjects : how many walks, the seed of every random choice, subjects (one
        calibration group each)
    fs_hz, noise_std, model_K, model_q, forward_ratio, standing_s : see :func:`synthetic_walk`
    n_runs : labelled running recordings (standing, 40–60 running steps, standing; activity
        ``running``, true_steps known, no distance so they do not calibrate walking models)
    n_sessions : unlabelled sessions (:func:`synthetic_session`: standing, walking, standing,
        running, standing, walking, standing; no activity, no segments), written as
        ``sessions/<id>.csv`` with their truth in ``sessions/<id>_bouts.csv``

    Returns
    -------
    dict: recordings, segments, events as DataFrames (what was written) and sessions
    (recording_id -> the bouts DataFrame of :func:`synthetic_session`).
    """
    if n_walks < 1 or n_subjects < 1 or n_runs < 0 or n_sessions < 0:
        raise ValueError("n_walks and n_subjects must be >= 1, n_runs and n_sessions >= 0")
    out = Path(out_dir)
    (out / "walks").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    recs: list[tuple] = []
    segs: list[tuple] = []
    evs: list[tuple] = []
    for i in range(n_walks):
        subject = f"synth{i % n_subjects + 1}"
        rid = f"{subject}_walk{i + 1:02d}"
        base_len = rng.uniform(0.55, 0.85)
        n_steps = int(rng.integers(30, 50))
        lengths = base_len * (1 + 0.03 * rng.standard_normal(n_steps))
        freq = 1.3 + 1.0 * (base_len - 0.5)  # Hz; longer steps come with faster cadence
        w = synthetic_walk(
            n_steps=n_steps, step_freq_hz=freq, step_lengths_m=lengths, fs_hz=fs_hz,
            noise_std=noise_std, seed=int(rng.integers(2**31)),
            tilt_rad=(float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2))),
            turn_deg=180.0 if i % 2 == 1 else 0.0, standing_s=standing_s, model_K=model_K,
            model_q=model_q, forward_ratio=forward_ratio, gyro_noise_std=0.002,
        )
        rel = f"walks/{rid}.csv"
        _imu_frame(w["t_s"], w["acc"], w["gyro"]).to_csv(out / rel, index=False, float_format="%.6f")
        recs.append((rid, rel, "t_s", "s", "ax,ay,az", "m/s^2", "gx,gy,gz", "rad/s", subject, "lower_back",
                     "walking", round(w["walked_distance_m"], 4), w["true_steps"], subject, "walk"))
        t_first, t_last = float(w["t_s"][0]), float(w["t_s"][-1])
        segs += [
            (rid, "standing_before", t_first, w["walk_start_s"], "stationary", None, 0, None),
            # the 180° turn is centred in the walk: out and back to the start; a straight walk does not return
            (rid, "walk", w["walk_start_s"], w["walk_end_s"], "walking", round(w["walked_distance_m"], 4), w["true_steps"],
             "yes" if i % 2 == 1 else "no"),
            (rid, "standing_after", w["walk_end_s"], t_last, "stationary", None, 0, None),
        ]
        evs += [(rid, round(float(s), 6), "step") for s in w["step_starts_s"]]
    sessions = {}
    plans = [("run", i, [("stationary", standing_s), ("running", int(rng.integers(40, 60))), ("stationary", standing_s)])
             for i in range(n_runs)]
    plans += [("session", i, [("stationary", 8.0), ("walking", int(rng.integers(25, 35))), ("stationary", 6.0),
                              ("running", int(rng.integers(25, 35))), ("stationary", 6.0),
                              ("walking", int(rng.integers(20, 30))), ("stationary", 8.0)])
              for i in range(n_sessions)]
    for kind, i, bouts in plans:
        subject = f"synth{i % n_subjects + 1}"
        rid = f"{subject}_{kind}{i + 1:02d}"
        w = synthetic_session(bouts, fs_hz=fs_hz, noise_std=noise_std, seed=int(rng.integers(2**31)),
                              tilt_rad=(float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2))),
                              model_K=model_K, model_q=model_q, forward_ratio=forward_ratio)
        folder = "walks" if kind == "run" else "sessions"
        (out / folder).mkdir(exist_ok=True)
        rel = f"{folder}/{rid}.csv"
        _imu_frame(w["t_s"], w["acc"], w["gyro"]).to_csv(out / rel, index=False, float_format="%.6f")
        evs += [(rid, round(float(s), 6), "step") for s in w["step_starts_s"]]
        b = w["bouts"]
        if kind == "run":
            n_run = int(b["n_steps"].sum())
            recs.append((rid, rel, "t_s", "s", "ax,ay,az", "m/s^2", "gx,gy,gz", "rad/s", subject, "lower_back",
                         "running", None, n_run, subject, "walk"))
            segs += [(rid, f"{m}_{j}" if m == "stationary" else m, st, en, m, None, int(n), None)
                     for j, (m, st, en, n) in enumerate(b[["mode", "start_s", "end_s", "n_steps"]].itertuples(index=False))]
        else:
            recs.append((rid, rel, "t_s", "s", "ax,ay,az", "m/s^2", "gx,gy,gz", "rad/s", subject, "lower_back",
                         None, None, None, subject, None))
            b.to_csv(out / "sessions" / f"{rid}_bouts.csv", index=False, float_format="%.6f")
            sessions[rid] = b
    recordings = pd.DataFrame(recs, columns=list(RECORDING_COLUMNS))
    recordings["true_steps"] = recordings["true_steps"].astype("Int64")  # whole numbers, empty when unknown
    segments = pd.DataFrame(segs, columns=["recording_id", "segment_id", "start_s", "end_s", "label",
                                           "walked_distance_m", "true_steps", "returns_to_start"])
    events = pd.DataFrame(evs, columns=["recording_id", "t_s", "kind"])
    recordings.to_csv(out / "recordings.csv", index=False)
    segments.to_csv(out / "segments.csv", index=False)
    events.to_csv(out / "events.csv", index=False)
    return {"recordings": recordings, "segments": segments, "events": events, "sessions": sessions}
