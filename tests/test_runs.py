"""true_runs: runs of consecutive True, hand-worked."""
from __future__ import annotations

import numpy as np

from pipeline.signal.runs import true_runs


def test_runs_hand_worked():
    assert true_runs(np.array([], bool)) == []
    assert true_runs(np.array([False, False])) == []
    assert true_runs(np.array([True])) == [(0, 1)]
    assert true_runs(np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], bool)) == [(0, 2), (3, 4), (6, 9)]


def test_a_false_join_splits_a_run():
    mask = np.array([1, 1, 1, 1, 0, 1], bool)
    joined = np.array([1, 0, 1, 1, 1], bool)  # elements 1 and 2 do not touch
    assert true_runs(mask, joined) == [(0, 2), (2, 4), (5, 6)]
