"""Load the real walking sets of ../shared/data as uniform records for the benchmarks.

One :class:`Walk` per recording: raw time (s), acceleration with gravity (m/s²), gyro (rad/s or
None), the reference segments (start, end, true steps, distance) and the reference step events.
The readers are tiny and independent of the pipeline's ingest (so that an ingest bug cannot hide
in the benchmark), and follow the same rules as data/manifests/make_manifests.py:

- ``oxford``: one segment per walk (the whole recording), true steps = 0→1 transitions of either
  foot pad (= stats.csv), events = those transitions; participant = the user.
- ``ipol``: the trial segment [TrialBoundaries] of 20 m, true steps = footsteps starting inside
  it, events = the contacts (heel strikes) that end those footsteps: a footstep is a swing,
  [toe-off, heel strike] (0.45 s long); participant = the subject. The events of every set are
  contacts (Oxford's foot pads, mobgap's initial contacts), so that a detector's lag behind a
  contact learned on one set is the lag on another.
- ``mobgap``: the reference walking bouts of segments.csv (first to last initial contact, true
  steps = contacts − 1, the bout's length), events = the contacts; participant = HA001/HA002;
  ``kind`` = "lab" (Test5, straight walks) or "daily" (Test11, simulated daily life).
- ``trundle``: the 50 m pieces cut at the wheel's metre ticks; their true steps are the PHONE
  PEDOMETER's count (``truth = "pedometer"``), not ground truth; no events.

``load_sets(data, names)`` returns the walks of the named sets (cached per set on disk);
``preprocessed(walk)`` caches :func:`pipeline.signal.preprocess.preprocess` per walk and
parameter set. Both caches live under $WALKDATA_CACHE (default /tmp/<user>-walkdata-cache), keyed
by the files, their sizes and mtimes, the parameters and the code that made them.
The step-length bench can reuse both.
"""
from __future__ import annotations

import csv
import dataclasses
import glob
import hashlib
import json
import os
import pickle
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pipeline.signal.preprocess import Preprocessed, PreprocessParams, preprocess  # noqa: E402
from pipeline.units import G0  # noqa: E402

SETS = ("oxford", "ipol", "mobgap", "trundle")
DEFAULT_DATA = Path(os.environ.get("PDR_SHARED_DATA", ROOT.parent / "shared" / "data"))


@dataclass
class Segment:
    """A reference segment: [start_s, end_s) on the recording's clock, s."""

    segment_id: str
    start_s: float
    end_s: float
    true_steps: int
    distance_m: float | None = None
    kind: str = ""  # mobgap: "lab" / "daily"


@dataclass
class Walk:
    """One recording of a set with its references."""

    dataset: str
    recording_id: str
    participant: str
    source: str  # the raw file
    t_s: np.ndarray
    acc: np.ndarray  # m/s², with gravity
    gyro: np.ndarray | None  # rad/s
    segments: list[Segment]
    events_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth: str = "reference"  # "pedometer" for the trundle wheel pieces


def _sorted_unique(t: np.ndarray, *arrays):
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    return (t[keep],) + tuple(None if a is None else a[order][keep] for a in arrays)


def _oxford(data: Path) -> list[Walk]:
    out = []
    stats = {}
    with open(data / "oxford-step-counter" / "stats.csv") as fh:
        for row in csv.reader(fh, skipinitialspace=True):
            if row and not row[0].startswith("#"):
                stats[row[0].strip()] = [c.strip() for c in row]
    for w in sorted(glob.glob(str(data / "oxford-step-counter" / "walks" / "*"))):
        f = os.path.join(w, "accelerometer.csv.gz")
        if not os.path.exists(f):
            continue
        a = pd.read_csv(f, header=None).to_numpy(float)
        t, acc = _sorted_unique(a[:, 0] * 1e-9, a[:, 2:5])
        sc = pd.read_csv(os.path.join(w, "stepcounter.csv"), header=None).to_numpy(float)
        ev = []
        for col in (1, 2):
            x = sc[:, col]
            ev.append(sc[np.flatnonzero((x[1:] == 1) & (x[:-1] == 0)) + 1, 0] * 1e-9)
        ev = np.sort(np.concatenate(ev))
        name = os.path.basename(w)
        user = stats.get(name, [name, "?"])[1]
        out.append(Walk("oxford", name, f"oxford:{user}", f, t, acc, None,
                        [Segment("walk", float(t[0]), float(t[-1]) + 1.0, int(ev.size))], ev))
    return out


def _ipol(data: Path) -> list[Walk]:
    out = []
    for f in sorted(glob.glob(str(data / "ipol-gait" / "GaitData" / "*_lb.txt"))):
        d = pd.read_csv(f, sep="\t", skiprows=1)
        t = d["PacketCounter"].to_numpy(float) / 100.0
        keep = np.concatenate([[True], np.diff(t) > 0]) & (t >= np.maximum.accumulate(t))
        acc = d[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy(float)[keep]
        gyr = d[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy(float)[keep]
        meta = json.load(open(f.replace("_lb.txt", ".json")))
        tb0, tb1 = (x / 100.0 for x in meta["TrialBoundaries"])
        foot = np.array(meta["LeftFootEvents"] + meta["RightFootEvents"], float).reshape(-1, 2) / 100.0
        inside = (foot[:, 0] >= tb0) & (foot[:, 0] < tb1)  # the trial's footsteps (true steps)
        ev = np.sort(foot[inside, 1])  # their contacts, s
        name = os.path.basename(f).replace("_lb.txt", "")
        out.append(Walk("ipol", f"ipol_{name}", f"ipol:S{int(meta['Subject']):02d}", f, t[keep], acc, gyr,
                        [Segment("trial", tb0, tb1, int(ev.size), 20.0)], ev))
    return out


def _mobgap(data: Path) -> list[Walk]:
    src = data / "mobgap-lab"
    recs = pd.read_csv(src / "recordings.csv")
    segs = pd.read_csv(src / "segments.csv")
    evs = pd.read_csv(src / "events.csv")
    out = []
    for r in recs.itertuples():
        f = src / r.path
        d = pd.read_csv(f)
        t, acc, gyr = _sorted_unique(d["t_s"].to_numpy(float), d[["acc_x_g", "acc_y_g", "acc_z_g"]].to_numpy(float) * G0,
                                     np.deg2rad(d[["gyr_x_dps", "gyr_y_dps", "gyr_z_dps"]].to_numpy(float)))
        kind = "lab" if "_Test5_" in r.recording_id else "daily"
        sg = [Segment(s.segment_id, float(s.start_s), float(s.end_s), int(s.true_steps), float(s.walked_distance_m),
                      kind) for s in segs[segs.recording_id == r.recording_id].itertuples()]
        ev = np.sort(evs.loc[evs.recording_id == r.recording_id, "t_s"].to_numpy(float))
        out.append(Walk("mobgap", r.recording_id, f"mobgap:{r.subject}", str(f), t, acc, gyr, sg, ev))
    return out


TRUNDLE_FILE = "fast_speed_2_conditioned_2.csv"


def _trundle(data: Path) -> list[Walk]:
    f = data / "trundlewheel" / TRUNDLE_FILE
    d = pd.read_csv(f, sep=";")
    t, acc, gyr = _sorted_unique(d["time"].to_numpy(float) * 1e-3,
                                 d[["m_accG_x", "m_accG_y", "m_accG_z"]].to_numpy(float),
                                 np.deg2rad(d[["m_rotTate_beta", "m_rotTate_gamma", "m_rotTate_alpha"]].to_numpy(float)))
    sys.path.insert(0, str(ROOT / "data" / "manifests"))
    from make_manifests import trundle_pieces  # the manifest's own cutting rule

    pieces = trundle_pieces(d["time"].to_numpy(float) * 1e-3, d["distance"].to_numpy(float), d["steps"].to_numpy(float))
    sg = [Segment(p["segment_id"], float(p["start_s"]), float(p["end_s"]), int(p["true_steps"]),
                  float(p["walked_distance_m"])) for p in pieces]
    return [Walk("trundle", "trundle_fast_speed_2", "trundle:1", str(f), t, acc, gyr, sg, truth="pedometer")]


_READERS = {"oxford": _oxford, "ipol": _ipol, "mobgap": _mobgap, "trundle": _trundle}
_FOLDERS = {"oxford": "oxford-step-counter", "ipol": "ipol-gait", "mobgap": "mobgap-lab", "trundle": "trundlewheel"}


def available(data: Path = DEFAULT_DATA) -> list[str]:
    """The sets present under ``data``."""
    return [s for s in SETS if (Path(data) / _FOLDERS[s]).is_dir()]


def load_sets(data: Path = DEFAULT_DATA, names=SETS, cache: bool = True) -> list[Walk]:
    """The walks of the named sets (those present), in a fixed order.

    With ``cache`` each set's walks are kept on disk (one pickle per set, keyed by the set's
    files, their sizes and mtimes, and this module's code): a second load reads no CSV.
    """
    out: list[Walk] = []
    for s in names:
        folder = Path(data) / _FOLDERS[s]
        if not folder.is_dir():
            continue
        if not cache:
            out += _READERS[s](Path(data))
            continue
        files = sorted(str(p) for p in folder.rglob("*") if p.is_file())
        stamp = [(f, os.stat(f).st_size, os.stat(f).st_mtime) for f in files]
        key = hashlib.sha1(json.dumps([s, str(folder.resolve()), stamp, _code_stamp(Path(__file__)),
                                   _code_stamp(ROOT / "data" / "manifests" / "make_manifests.py")]).encode()).hexdigest()[:20]
        path = cache_dir() / f"walks-{s}-{key}.pkl"
        if path.exists():
            with open(path, "rb") as fh:
                out += pickle.load(fh)
            continue
        walks = _READERS[s](Path(data))
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(walks, fh)
        os.replace(tmp, path)
        out += walks
    return out


def cache_dir() -> Path:
    d = Path(os.environ.get("WALKDATA_CACHE", f"/tmp/{os.environ.get('USER', 'pdr')}-walkdata-cache"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def preprocessed(walk: Walk, params: PreprocessParams | None = None) -> Preprocessed:
    """preprocess() of one walk, cached on disk by raw file (size, mtime), recording and parameters."""
    p = params or PreprocessParams()
    st = os.stat(walk.source)
    key = hashlib.sha1(json.dumps([walk.recording_id, walk.source, st.st_size, st.st_mtime,
                                   dataclasses.asdict(p), _code_stamp(PREPROCESS_PY)]).encode()).hexdigest()[:20]
    path = cache_dir() / f"{key}.pkl"
    if path.exists():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    pre = preprocess(walk.t_s, walk.acc, walk.gyro, p)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(pre, fh)
    os.replace(tmp, path)
    return pre


PREPROCESS_PY = ROOT / "pipeline" / "signal" / "preprocess.py"


def preprocessed_stamp(params: PreprocessParams | None = None) -> str:
    """What the preprocessed walks depend on besides the raw files: the parameters and the code."""
    return json.dumps([dataclasses.asdict(params or PreprocessParams()), _code_stamp(PREPROCESS_PY)])


def _code_stamp(f: Path) -> str:
    """Changes whenever the code in ``f`` changes, so that a cached result is never stale."""
    return hashlib.sha1(Path(f).read_bytes()).hexdigest()[:12]
