"""Step detection (chapter 3.1, steps 3–4), step patterns p1…p6 (eq. 7–12) and step-event scoring.

The package by concern:

- :mod:`~pipeline.signal.steps.params`: :class:`StepParams` (TOML ``[steps]``) and the step columns;
- :mod:`~pipeline.signal.steps.detect`: crossings, local thresholds, periodicity, bouts, :func:`detect_steps`;
- :mod:`~pipeline.signal.steps.bridging`: steps the crossings do not show (local cadence, gaps, turns);
- :mod:`~pipeline.signal.steps.patterns`: the patterns of a step (eq. 7–12);
- :mod:`~pipeline.signal.steps.events`: matching detections to reference events.

Every public name is importable from ``pipeline.signal.steps`` as before.
"""
from __future__ import annotations

from pipeline.signal.steps.bridging import (
    cadence_fill,
    gap_overlap,
    interval_activity,
    interval_period,
    local_step_period,
    lost_steps,
    turn_angle,
    turn_steps,
    turning_mask,
    vertical_heading,
)
from pipeline.signal.steps.detect import (
    bout_links,
    bout_mask,
    candidate_crossings,
    crossing_level,
    detect_step_starts,
    detect_steps,
    extend_bouts,
    interval_longest,
    longest_step,
    periodicity,
    stationary_mask,
    step_similarity,
)
from pipeline.signal.steps.events import MISS_REASONS, estimate_offset, match_events, miss_reasons
from pipeline.signal.steps.params import G0, LEVEL_MODES, PATTERNS, Q_VALUES, STEP_COLUMNS, StepParams
from pipeline.signal.steps.patterns import step_patterns

__all__ = [
    "G0", "LEVEL_MODES", "MISS_REASONS", "PATTERNS", "Q_VALUES", "STEP_COLUMNS", "StepParams",
    "bout_links", "bout_mask", "cadence_fill", "candidate_crossings", "crossing_level", "detect_step_starts",
    "detect_steps", "estimate_offset", "extend_bouts", "gap_overlap", "interval_activity", "interval_longest", "interval_period", "local_step_period", "longest_step", "lost_steps",
    "match_events", "miss_reasons", "periodicity", "stationary_mask", "step_patterns", "step_similarity", "turn_angle", "turn_steps", "turning_mask",
    "vertical_heading",
]
