"""data/manifests/make_manifests.py: the trundle-wheel pieces (synthetic truth) and the real folders."""
from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from conftest import ROOT, shared_set

_spec = importlib.util.spec_from_file_location("make_manifests", ROOT / "data" / "manifests" / "make_manifests.py")
mm = importlib.util.module_from_spec(_spec)
sys.modules["make_manifests"] = mm
_spec.loader.exec_module(mm)


def test_trundle_pieces_cut_at_wheel_ticks():
    # a walk at 1.25 m/s from t = 2 s (standing before), 1.8 steps/s: a tick every 0.8 s, the
    # pedometer counts one step every 1/1.8 s; 130 m walked -> two whole 50 m pieces
    t = np.arange(0.0, 2.0 + 130 / 1.25, 0.01)
    d = np.clip((t - 2.0) * 1.25, 0, None)
    d = np.floor(d)  # the wheel's count ...
    # ... linearly interpolated between its ticks, as the conditioned export does
    tick_t = 2.0 + np.arange(0, 131) / 1.25
    d = np.interp(t, tick_t, np.arange(0, 131))
    steps = np.clip((t - 2.0) * 1.8, 0, None)
    rows = mm.trundle_pieces(t.tolist(), d.tolist(), steps.tolist())
    assert [r["segment_id"] for r in rows] == ["pedometer_m0000-0050", "pedometer_m0050-0100"]
    assert float(rows[0]["start_s"]) == pytest.approx(0.0, abs=0.02)  # flat 0 m before the first tick: t[0]
    assert float(rows[0]["end_s"]) == pytest.approx(2.0 + 50 / 1.25, abs=0.02)
    assert float(rows[1]["end_s"]) == pytest.approx(2.0 + 100 / 1.25, abs=0.02)
    assert rows[1]["true_steps"] == round(50 / 1.25 * 1.8)  # 72 pedometer steps over 40 s
    assert all(r["walked_distance_m"] == 50.0 for r in rows)


def test_trundlewheel_folder(tmp_path):
    shared = shared_set("trundlewheel").parent
    assert mm.trundlewheel(shared, tmp_path / "tw") == 1
    from pipeline.manifest import read_manifest

    m = read_manifest(tmp_path / "tw")
    (spec,) = m.recordings
    assert spec.ok, spec
    assert len(spec.segments) == 20  # 1002 m: twenty whole 50 m pieces
    total = sum(s.true_steps for s in spec.segments)
    assert 1000 <= total <= 1068  # the pedometer counted 1068 over the whole walk
    assert all(s.segment_id.startswith("pedometer_") for s in spec.segments)


def test_mobgap_lab_folder(tmp_path):
    shared = shared_set("mobgap-lab").parent
    assert mm.mobgap_lab(shared, tmp_path / "mg") == 6
    from pipeline.manifest import read_manifest

    m = read_manifest(tmp_path / "mg")
    assert all(s.ok for s in m.recordings)
    assert sum(len(s.segments) for s in m.recordings) == 11


@pytest.mark.realdata
def test_ipol_folder_events_are_heel_strikes_and_standing_holds_no_footstep(tmp_path):
    """newuser6 M1, M4: the events were the footsteps' starts (toe-offs) while the README names
    heel strikes, and the stretch after the trial was labelled stationary though 26 trials annotate
    walking-off footsteps there (36 of 166 'stationary' training windows held steps)."""
    import json

    import pandas as pd

    src = shared_set("ipol-gait")
    assert mm.ipol(src.parent, tmp_path / "ip") > 60
    ev = pd.read_csv(tmp_path / "ip" / "events.csv")
    seg = pd.read_csv(tmp_path / "ip" / "segments.csv")
    meta = json.loads((src / "GaitData" / "1-1.json").read_text())
    ends = sorted(e[1] / 100.0 for e in meta["LeftFootEvents"] + meta["RightFootEvents"])
    np.testing.assert_allclose(ev.loc[ev.recording_id == "ipol_1-1", "t_s"], ends, atol=0.006)
    still = seg[seg.label == "stationary"]
    for r in still.itertuples():  # no annotated contact inside a standing segment
        t = ev.loc[ev.recording_id == r.recording_id, "t_s"].to_numpy()
        assert not np.any((t > r.start_s + 0.011) & (t < r.end_s)), r
