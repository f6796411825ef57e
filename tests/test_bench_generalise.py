"""bench/eval_generalise.py's handling of the references (synthetic walks with known contacts)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import eval_generalise as eg  # noqa: E402
import walkdata as wd  # noqa: E402

from pipeline.signal.steps import match_events  # noqa: E402


def _walk(dataset: str, events: list[float], segments: list[tuple[float, float, int]]) -> wd.Walk:
    return wd.Walk(dataset, "r", "p", "f", np.zeros(1), np.zeros((1, 3)), None,
                   [wd.Segment(f"wb{i}", a, b, n) for i, (a, b, n) in enumerate(segments)], np.asarray(events, float))


def test_a_contact_listed_twice_is_one_contact_and_one_step():
    # mobgap's HA001 Test11 wb3 starts 76.41, 76.42 s (same foot): 16 contacts listed, 15 "steps"
    ev = [76.41, 76.42, 77.9, 78.52, 78.98, 79.91]
    w = _walk("mobgap", ev, [(76.41, 79.91, 5)])
    # one detection per real contact: as listed, one-to-one matching can never match both copies
    det = np.array([76.45, 77.92, 78.5, 79.0, 79.9])
    assert match_events(det, w.events_s, 0.25)["recall"] == 5 / 6
    (m,), n = eg.merge_listed_twice([w])
    assert n == 1
    assert m.events_s.tolist() == [76.41, 77.9, 78.52, 78.98, 79.91]
    assert m.segments[0].true_steps == 4  # contacts − 1
    assert match_events(det, m.events_s, 0.25)["recall"] == 1.0
    # contacts 0.2 s apart are two (a sprint's steps are 0.25 s apart), and other sets are left alone
    w2 = _walk("mobgap", [1.0, 1.2, 1.8], [(1.0, 1.8, 2)])
    assert eg.merge_listed_twice([w2])[1] == 0
    ox = _walk("oxford", [1.0, 1.05, 1.6], [(0.0, 2.0, 3)])
    (o,), n = eg.merge_listed_twice([ox])
    assert n == 0 and o is ox
