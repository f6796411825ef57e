"""Closure error and U-turn angle of the PDR heading on the IPOL out-and-back walks.

Reads the raw IPOL files directly (tiny reader, no dependency on the pipeline's ingest): 100 Hz
Xsens MTw at L5, tab separated, line 1 a comment, line 2 the header; time = PacketCounter / 100
(dropped packets are missing rows, so the real time stamps are used, never the row index).

Step times are the *reference* footstep events of the json (start packet of each foot event,
both feet merged); the step length is 20 m / n_steps (the step detector and the step-length model
are other stages). With ``--step-length p5`` (or p4) the bench instead uses the chapter's
step-length model Δs = K·p^q (eq. 13) with K from eq. 14 fitted leave-one-subject-out (the trials of
the other subjects, 20 m each), p5 = max − min of the 5 Hz low-passed acceleration norm over the
step (eq. 11), p4 = ∫|a_n − mean a_n| dt (eq. 10) — a stand-in for the pipeline's step-length stage.
The heading is pipeline.signal.heading.step_headings (eq. 17-18), the track
eq. 19. Printed per trial: closure error |end − start| / 20 m and the measured turn (mean heading
of the steps after the U-turn minus the steps before it).

Usage: python bench/eval_pdr.py [N_TRIALS] [--data DIR] [--bias-mode interpolate|first|mean|none]
                                [--step-length fixed|p4|p5] [--q Q]
       N_TRIALS = 0 (default) means all trials.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scipy import signal as sps  # noqa: E402

from pipeline.signal.heading import HeadingParams, closure_error, propagate, step_headings  # noqa: E402

FS_HZ = 100.0
WALKED_M = 20.0


def read_trial(txt: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """t_s (s), acc (n,3) m/s^2, gyro (n,3) rad/s and the json metadata of one IPOL trial."""
    data = np.loadtxt(txt, delimiter="\t", skiprows=2, usecols=range(7))
    keep = np.concatenate([[True], np.diff(data[:, 0]) > 0])  # a repeated PacketCounter: keep the first
    if not keep.all():
        print(f"note: {txt.name}: dropped {int((~keep).sum())} row(s) with a repeated/decreasing PacketCounter", file=sys.stderr)
    data = data[keep]
    t_s = data[:, 0] / FS_HZ
    meta = json.loads(txt.with_name(txt.name.replace("_lb.txt", ".json")).read_text())
    return t_s, data[:, 1:4], data[:, 4:7], meta


def reference_steps(meta: dict) -> tuple[np.ndarray, np.ndarray]:
    """Step start / end times (s) inside the trial: start packets of both feet's events, merged.

    The json also annotates footsteps after the trial's end (the subject turns round to walk back
    to the start); those are outside the 20 m and are left out. A step ends where the next one
    starts; the last one at the end packet of its event.
    """
    t0, t1 = meta["TrialBoundaries"]
    events = sorted(ev for ev in meta["LeftFootEvents"] + meta["RightFootEvents"] if t0 <= ev[0] < t1)
    if not events:
        raise ValueError("no footstep events inside TrialBoundaries")
    starts = np.array([ev[0] for ev in events], float)
    ends = np.append(starts[1:], max(min(events[-1][1], t1), starts[-1] + 1))
    return starts / FS_HZ, ends / FS_HZ


def step_pattern(t_s: np.ndarray, acc: np.ndarray, ts: np.ndarray, te: np.ndarray, name: str) -> np.ndarray:
    """Step signal pattern p4 (eq. 10, m/s) or p5 (eq. 11, m/s^2) of each step."""
    sos = sps.butter(4, 5.0 / (0.5 * FS_HZ), output="sos")
    a_n = np.linalg.norm(sps.sosfiltfilt(sos, acc, axis=0), axis=1)  # eq. 6 (with its squares)
    lo, hi = np.searchsorted(t_s, ts), np.searchsorted(t_s, te)
    g = a_n.mean()
    out = np.full(ts.size, np.nan)
    for k, (a, b) in enumerate(zip(lo, hi, strict=True)):
        if b - a >= 2:
            if name == "p5":
                out[k] = a_n[a:b].max() - a_n[a:b].min()  # eq. 11
            else:
                out[k] = np.trapezoid(np.abs(a_n[a:b] - g), t_s[a:b])  # eq. 10
    return np.where(np.isfinite(out), out, np.nanmedian(out))


def evaluate(trial: dict, params: HeadingParams, step_lengths: np.ndarray | None = None) -> dict:
    t_s, acc, gyro, meta = trial["t_s"], trial["acc"], trial["gyro"], trial["meta"]
    ts, te = trial["ts"], trial["te"]
    res = step_headings(t_s, acc, gyro, FS_HZ, ts, te, 0.0, params)
    ds = np.full(ts.size, WALKED_M / ts.size) if step_lengths is None else step_lengths
    x, y = propagate(ds, res.heading_rad)
    u0, u1 = (b / FS_HZ for b in meta["UTurnBoundaries"])
    before = res.heading_rad[te <= u0]
    after = res.heading_rad[ts >= u1]
    turn = np.degrees(after.mean() - before.mean()) if before.size and after.size else np.nan
    n_expected = int(round((t_s[-1] - t_s[0]) * FS_HZ)) + 1
    return {
        "trial": trial["name"],
        "closure_pct": 100 * closure_error(x, y, WALKED_M),
        "turn_deg": turn,
        "n_steps": ts.size,
        "dropped_pct": 100 * (1 - t_s.size / n_expected),
        "stationary_pct": 100 * res.stationary_fraction,
        "bias_deg_s": np.degrees(res.bias_vertical_rad_s),
        "tilt_deg": res.tilt_deg,
        "warn": "; ".join(res.warnings),
    }


def loso_step_lengths(trials: list[dict], pattern: str, q: float) -> list[np.ndarray]:
    """Δs = K·p^q (eq. 13), K by eq. 14 from the other subjects' trials (leave-one-subject-out)."""
    pq = [step_pattern(tr["t_s"], tr["acc"], tr["ts"], tr["te"], pattern) ** q for tr in trials]
    subj = [tr["name"].split("-")[0] for tr in trials]
    out = []
    for i in range(len(trials)):
        others = [j for j in range(len(trials)) if subj[j] != subj[i]]
        if not others:
            raise SystemExit("leave-one-subject-out needs trials of at least two subjects")
        k = WALKED_M * len(others) / sum(pq[j].sum() for j in others)  # eq. 14
        out.append(k * pq[i])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("n_trials", nargs="?", type=int, default=0, help="number of trials (0 = all)")
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "ipol-gait" / "GaitData")
    ap.add_argument("--bias-mode", default=HeadingParams().bias_mode)
    ap.add_argument("--integration", default=HeadingParams().integration)
    ap.add_argument("--step-length", choices=("fixed", "p4", "p5"), default="fixed",
                    help="fixed = 20 m / n_steps; p4/p5 = K·p^q with K fitted leave-one-subject-out")
    ap.add_argument("--q", type=float, default=1.0, help="exponent q of the p^q step-length model")
    args = ap.parse_args()
    files = sorted(args.data.glob("*_lb.txt"), key=lambda p: [int(v) for v in p.name[:-7].split("-")])
    if args.n_trials > 0:
        files = files[: args.n_trials]
    if not files:
        sys.exit(f"no *_lb.txt files in {args.data}")
    params = HeadingParams(bias_mode=args.bias_mode, integration=args.integration)
    trials = []
    for f in files:
        t_s, acc, gyro, meta = read_trial(f)
        ts, te = reference_steps(meta)
        trials.append({"name": f.name.replace("_lb.txt", ""), "t_s": t_s, "acc": acc, "gyro": gyro, "meta": meta, "ts": ts, "te": te})
    lengths = [None] * len(trials) if args.step_length == "fixed" else loso_step_lengths(trials, args.step_length, args.q)
    rows = [evaluate(tr, params, ds) for tr, ds in zip(trials, lengths, strict=True)]
    print(f"{'trial':>6} {'closure%':>9} {'turn°':>8} {'steps':>5} {'drop%':>6} {'still%':>6} {'bias°/s':>8} {'tilt°':>6}  warnings")
    for r in rows:
        print(f"{r['trial']:>6} {r['closure_pct']:9.2f} {r['turn_deg']:8.1f} {r['n_steps']:5d} {r['dropped_pct']:6.1f} "
              f"{r['stationary_pct']:6.1f} {r['bias_deg_s']:8.3f} {r['tilt_deg']:6.1f}  {r['warn']}")
    c = np.array([r["closure_pct"] for r in rows])
    t = np.array([r["turn_deg"] for r in rows])
    sl = "20 m / n_steps" if args.step_length == "fixed" else f"K·{args.step_length}^{args.q:g} (LOSO eq. 14)"
    print(f"\n{len(rows)} trials, bias_mode={params.bias_mode}, step length {sl}: median closure error {np.median(c):.2f} % of {WALKED_M:g} m "
          f"(p75 {np.percentile(c, 75):.2f} %, max {c.max():.2f} %); median |turn| {np.nanmedian(np.abs(t)):.1f} deg "
          f"(median |turn|-180 = {np.nanmedian(np.abs(t)) - 180:+.1f} deg)")


if __name__ == "__main__":
    main()
