"""The column contract of ``results.duckdb``: every public table, its columns and the rules its rows obey.

This module is the one list of the public schema. From it come

* the empty tables a run creates when no recording produced rows (:func:`empty_table_sql`) and the
  columns a table is given when some recordings lack them (:func:`conform`);
* the README's table list (:func:`readme_tables`; ``python -m pipeline.schema`` rewrites it, a test
  fails when the README drifts);
* the checks that run at the end of every run (:func:`contract_checks`): columns and types as
  declared, not null, accepted values, unique keys, ranges. The hand-written cross-table rules are
  ``sql/checks/*.sql``. A check is a select of the rows that break its rule.

Types are DuckDB's. Units are SI (``1`` for a dimensionless number or a fraction, empty for text,
flags and counts). A range ignores NULL and NaN (NaN means "undefined", e.g. the precision of a
recording without reference events); ``not_null`` forbids NULL only.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

VARCHAR, DOUBLE, BIGINT, INTEGER, BOOLEAN = "VARCHAR", "DOUBLE", "BIGINT", "INTEGER", "BOOLEAN"
TIMESTAMPTZ = "TIMESTAMP WITH TIME ZONE"


@dataclass(frozen=True)
class Column:
    name: str
    type: str
    unit: str = ""
    doc: str = ""
    not_null: bool = False
    accepted: tuple[str, ...] = ()
    ge: float | None = None  # value >= ge
    gt: float | None = None  # value > gt
    le: float | None = None  # value <= le


@dataclass(frozen=True)
class Table:
    name: str
    doc: str
    columns: tuple[Column, ...]
    unique: tuple[str, ...] = ()
    extra: tuple[Column, ...] = field(default=())  # columns shown in the README only as a group

    @property
    def all_columns(self) -> tuple[Column, ...]:
        return self.columns + self.extra

    def column(self, name: str) -> Column:
        for c in self.all_columns:
            if c.name == name:
                return c
        raise KeyError(f"{self.name} has no column {name!r}")


def c(name: str, type_: str, unit: str = "", doc: str = "", *, req: bool = False, values: tuple[str, ...] = (),
      ge: float | None = None, gt: float | None = None, le: float | None = None) -> Column:
    return Column(name, type_, unit, doc, req, tuple(values), ge, gt, le)


def _id(req: bool = True) -> Column:
    return c("recording_id", VARCHAR, req=req)


def _frac(name: str, doc: str = "", req: bool = False) -> Column:
    return c(name, DOUBLE, "1", doc, req=req, ge=0.0, le=1.0)


SENSORS = ("acc", "gyro")
AXES = ("x", "y", "z")
PATTERNS = ("p1", "p2", "p3", "p4", "p5", "p6")
GRADES = ("navigation", "tactical", "consumer", "below consumer")
MODELS = ("gauss_bayes", "lda_gauss_bayes", "lda", "random_forest")
SCHEMES = ("loso", "holdout", "recording_cv", "per_subject", "in_sample", "applied")

_P = (c("p1", DOUBLE, "1/s", "step frequency (eq. 7)"),
      c("p2", DOUBLE, "(m/s²)²", "acceleration variance (eq. 8)"),
      c("p3", DOUBLE, "(m/s²)²", "acceleration variance, other form (eq. 9)"),
      c("p4", DOUBLE, "m/s", "integrated acceleration (eq. 10)"),
      c("p5", DOUBLE, "m/s²", "acceleration range (eq. 11)"),
      c("p6", DOUBLE, "m/s²", "acceleration range, other form (eq. 12)"))

_STEP = (_id(), c("step_index", BIGINT, doc="0-based, in time order", req=True, ge=0),
         c("t_start_s", DOUBLE, "s", "start of the step", req=True),
         c("t_end_s", DOUBLE, "s", "end of the step", req=True), *_P)

_BUDGET = (c("duration_s", DOUBLE, "s", "simulated walk duration", req=True, gt=0),
           c("distance_m", DOUBLE, "m", "simulated walked distance", req=True, gt=0),
           c("n_runs", BIGINT, doc="Monte Carlo runs", req=True, gt=0),
           c("seed", BIGINT, doc="random seed", req=True),
           c("median_position_error_m", DOUBLE, "m", req=True, ge=0),
           c("p95_position_error_m", DOUBLE, "m", req=True, ge=0),
           c("median_relative_error_pct", DOUBLE, "%", req=True, ge=0),
           c("p95_relative_error_pct", DOUBLE, "%", req=True, ge=0),
           c("median_heading_error_deg", DOUBLE, "°", req=True, ge=0),
           c("p95_heading_error_deg", DOUBLE, "°", req=True, ge=0),
           c("walk_path", VARCHAR, doc="the simulated walk: steps, turns and whether the path is open", req=True))


def _noise_ci(name: str, unit: str) -> tuple[Column, ...]:
    return (c(f"{name}_lo", DOUBLE, unit, "lower bound of the 68 % interval", ge=0),
            c(f"{name}_hi", DOUBLE, unit, "upper bound of the 68 % interval", ge=0),
            c(f"{name}_bound", BOOLEAN, doc="the value is an upper bound only"))


_GU = "rad/s or m/s²"

TABLES: tuple[Table, ...] = (
    Table("runs", "one row per run that checked the recordings (history kept; a run the quick check "
          "found unchanged writes nothing, see pipeline/quick.py)", (
        c("run_id", VARCHAR, req=True), c("started_at", TIMESTAMPTZ, req=True), c("finished_at", TIMESTAMPTZ, req=True),
        c("config_hash", VARCHAR, req=True), c("code_version", VARCHAR, req=True),
        c("n_recordings", BIGINT, req=True, ge=0), c("n_ok", BIGINT, req=True, ge=0),
        c("n_failed", BIGINT, req=True, ge=0), c("n_skipped", BIGINT, doc="unchanged, reused", req=True, ge=0),
        c("data_dir", VARCHAR), c("config_source", VARCHAR), c("config_json", VARCHAR),
        c("set_inputs_key", VARCHAR, doc="digest of what the set stages read; equal to the last run's: "
          "its tables were reused")),
        unique=("run_id",)),
    Table("recordings", "one row per manifest recording, with what ingest found", (
        _id(), c("path", VARCHAR, req=True), c("manifest_row", BIGINT, req=True), c("subject", VARCHAR),
        c("placement", VARCHAR), c("activity", VARCHAR), c("purpose", VARCHAR), c("calibration_group", VARCHAR),
        c("split", VARCHAR), c("walked_distance_m", DOUBLE, "m", gt=0), c("true_steps", BIGINT, ge=0),
        c("x0_m", DOUBLE, "m"), c("y0_m", DOUBLE, "m"), c("psi0_rad", DOUBLE, "rad"),
        c("returns_to_start", BOOLEAN, doc="the manifest says the walk ends where it started"),
        c("fs_hz", DOUBLE, "Hz", "from the time stamps", gt=0), c("fs_nominal_hz", DOUBLE, "Hz", gt=0),
        c("n_samples", BIGINT, ge=0), c("duration_s", DOUBLE, "s", ge=0), c("t_first_s", DOUBLE, "s"),
        c("has_gyro", BOOLEAN), c("median_norm_ms2", DOUBLE, "m/s²", ge=0), c("n_gaps", BIGINT, ge=0),
        _frac("missing_fraction"), c("gravity_free", BOOLEAN, doc="acceleration without gravity"),
        c("flatline", BOOLEAN, doc="a stuck axis found"),
        c("status", VARCHAR, req=True, values=("ok", "failed")), c("error", VARCHAR),
        c("warnings", VARCHAR), c("processing_s", DOUBLE, "s", ge=0), c("processed_at", VARCHAR),
        c("reused", BOOLEAN, doc="unchanged since the last run", req=True)),
        unique=("recording_id",)),
    Table("segments", "the manifest's segments, or one segment covering each recording", (
        _id(), c("segment_id", VARCHAR, req=True), c("start_s", DOUBLE, "s"), c("end_s", DOUBLE, "s"),
        c("label", VARCHAR), c("walked_distance_m", DOUBLE, "m", gt=0), c("true_steps", BIGINT, ge=0),
        c("returns_to_start", BOOLEAN, doc="the walk ends where it started (segment's manifest value, else the "
                                           "recording's; NULL: not said)"),
        c("whole_recording", BOOLEAN, req=True)),
        unique=("recording_id", "segment_id")),
    Table("events", "reference step events of the manifest's events.csv", (
        _id(), c("t_s", DOUBLE, "s", req=True), c("kind", VARCHAR, req=True, values=("step",)))),
    Table("steps", "detected steps with their patterns", (
        *_STEP, c("piece", BIGINT, doc="continuous piece of the recording; -1: an inferred step in a hole between pieces", ge=-1),
        c("level_ms2", DOUBLE, "m/s²", "the norm's crossing level (adaptive g)"),
        c("peak_height_ms2", DOUBLE, "m/s²"), c("rise_rate_ms3", DOUBLE, "m/s³"),
        c("inferred", BOOLEAN, doc="a step the norm cannot show, added in a dropped-packet gap, a turn, or between the crossings of a placement that shows only the stride", req=True),
        c("patterns_imputed", BOOLEAN, doc="p2…p6 taken from neighbouring steps (samples missing)", req=True),
        c("heading_rad", DOUBLE, "rad", "eq. 18; NULL without a gyro"),
        c("heading_gap_s", DOUBLE, "s", "the longest gap of dropped samples since the previous step across which "
          "the heading is unknown (inside a turn, or longer than [heading] unknown_gap_s); NULL: none", gt=0)),
        unique=("recording_id", "step_index")),
    Table("norm_series", "the acceleration norm (eq. 6) behind the step figures of steps.md", (
        _id(), c("figure", VARCHAR, doc="`step_detection`: 10 s from 1 s before the first step; `motion_modes`: the "
                 "whole recording without labels, as the minimum and maximum of 2000 equal bins", req=True,
                 values=("step_detection", "motion_modes")),
        c("t_s", DOUBLE, "s", req=True), c("norm_ms2", DOUBLE, "m/s²", req=True, ge=0)),
        unique=("recording_id", "figure", "t_s")),
    Table("recording_labels", "whether a recording has labels (activity or a labelled segment)", (
        _id(), c("has_labels", BOOLEAN, req=True)), unique=("recording_id",)),
    Table("motion_intervals", "runs of accepted windows of one predicted mode in recordings without labels", (
        _id(), c("interval_index", INTEGER, req=True, ge=0), c("label", VARCHAR, req=True),
        c("model", VARCHAR, req=True, values=MODELS), c("start_s", DOUBLE, "s", req=True),
        c("end_s", DOUBLE, "s", req=True), c("n_windows", BIGINT, req=True, gt=0),
        _frac("mean_posterior", req=True)),
        unique=("recording_id", "interval_index")),
    Table("walk_edges", "steps that continue a PDR interval's rhythm past its edge (recordings without labels)", (
        _id(), c("interval_index", INTEGER, doc="the PDR interval (motion_intervals.interval_index)", req=True, ge=0),
        c("side", VARCHAR, doc="end: after the interval; start: before it", req=True, values=("end", "start")),
        c("edge_s", DOUBLE, "s", "the interval's end (side end) or start", req=True),
        c("period_s", DOUBLE, "s", "median interval between the interval's consecutive steps", req=True, gt=0),
        c("n_steps", BIGINT, doc="steps past the edge that continue the rhythm", req=True, gt=0),
        c("first_mid_s", DOUBLE, "s", "midpoint of the first of them", req=True),
        c("last_mid_s", DOUBLE, "s", "midpoint of the last of them", req=True),
        c("quiet_s", DOUBLE, "s", "time without a step beyond the outermost of them"),
        c("stretch_labels", VARCHAR, doc="the modes of the intervals holding them (none: no interval)", req=True),
        c("kept", BOOLEAN, doc="they feed PDR (pdr_steps): they end in a stop within a window, in still modes", req=True),
        c("reason", VARCHAR, doc="why they are not kept", values=("another motion mode", "no stop within a window"))),
        unique=("recording_id", "interval_index", "side")),
    Table("pdr_steps", "the steps that feed counts, models, distances and tracks (chapter 4.4)", (
        *_STEP, c("piece", BIGINT, doc="-1: an inferred step in a hole between pieces", ge=-1), c("level_ms2", DOUBLE, "m/s²"), c("peak_height_ms2", DOUBLE, "m/s²"),
        c("rise_rate_ms3", DOUBLE, "m/s³"), c("inferred", BOOLEAN, req=True), c("patterns_imputed", BOOLEAN, req=True),
        c("heading_rad", DOUBLE, "rad"), c("heading_gap_s", DOUBLE, "s", gt=0),
        c("mode_source", VARCHAR, doc="labels: recording has labels; classifier: steps in a pdr_modes interval "
                                      "(or continuing its rhythm to a stop, walk_edges); "
                                      "unclassified: no labels, nothing to train on", req=True,
          values=("labels", "classifier", "unclassified")),
        c("stretch_label", VARCHAR, doc="label (or applied mode) of the stretch holding the step's midpoint"),
        c("stretch_is_pdr_mode", BOOLEAN, doc="stretch_label is one of [classify] pdr_modes")),
        unique=("recording_id", "step_index")),
    Table("step_segments", "each step of pdr_steps with the segment holding its midpoint", (
        _id(), c("segment_id", VARCHAR, req=True), *_STEP[1:]),
        unique=("recording_id", "step_index")),
    Table("step_count_errors", "detected against true step counts per segment", (
        _id(), c("segment_id", VARCHAR, req=True), c("label", VARCHAR),
        c("true_steps", BIGINT, req=True, ge=0), c("detected_steps", BIGINT, req=True, ge=0),
        c("rel_error", DOUBLE, "1", "(detected − true)/true", ge=-1.0),
        c("cadence_sps", DOUBLE, "steps/s", "independent cadence over the periodic time (step_cadence)", ge=0),
        c("cadence_steps", DOUBLE, "", "the count that cadence implies", ge=0),
        c("cadence_disagreement", DOUBLE, "1", "(detected − cadence_steps)/cadence_steps"),
        c("cadence_flagged", BOOLEAN, doc="disagreement > [cadence] max_disagreement, or periodic motion with no step"),
        c("cadence_reason", VARCHAR), c("reason", VARCHAR, doc="no step detected in the segment (kept, never dropped)")),
        unique=("recording_id", "segment_id")),
    Table("step_cadence", "detected counts beside an independent cadence estimate (autocorrelation of the norm)", (
        _id(), c("scope", VARCHAR, doc="recording (segment_id all: every detected step), or one walking or counted "
                 "segment (steps by midpoint)", req=True, values=("recording", "segment")),
        c("segment_id", VARCHAR, req=True), c("start_s", DOUBLE, "s", req=True), c("end_s", DOUBLE, "s", req=True),
        c("detected_steps", BIGINT, req=True, ge=0),
        c("cadence_sps", DOUBLE, "steps/s", "mean cadence over the periodic time", ge=0),
        c("periodic_s", DOUBLE, "s", "time of periodic motion", ge=0),
        c("cadence_steps", DOUBLE, "", "the count that cadence implies; NaN in a span labelled a mode in which "
          "nobody walks ([classify] still_modes: its periodic motion implies no step)", ge=0),
        c("cadence_disagreement", DOUBLE, "1", "(detected − cadence_steps)/cadence_steps"),
        c("count_resolution_steps", DOUBLE, "", "smallest count difference the cadence estimate resolves over the "
          "span (ends of periodic motion, lag resolution); a smaller one is flagged only when a count reaches 3 steps", ge=0),
        c("silent_periodic_s", DOUBLE, "s", "longest periodic stretch over [cadence] min_silent_s with no step", ge=0),
        c("silent_start_s", DOUBLE, "s", "where that stretch starts (NULL when there is none); steps.md's figure "
          "of a recording shows its excerpt from there"),
        c("flagged", BOOLEAN, doc="also a doubtful-step-count warning in recordings.warnings", req=True),
        c("reason", VARCHAR)),
        unique=("recording_id", "segment_id")),
    Table("step_event_scores", "detected step starts against reference events", (
        _id(), c("scope", VARCHAR, doc="recording, or one labelled walking segment", req=True,
                 values=("recording", "segment")),
        c("segment_id", VARCHAR), c("n_reference", BIGINT, req=True, ge=0), c("n_detected", BIGINT, req=True, ge=0),
        _frac("precision"), _frac("recall"), c("timing_error_s", DOUBLE, "s", ge=0),
        c("offset_s", DOUBLE, "s", "detector start − event"), c("tolerance_s", DOUBLE, "s", gt=0))),
    Table("segment_quality", "samples lost to dropped packets per segment", (
        _id(), c("segment_id", VARCHAR, req=True), c("n_samples", BIGINT, req=True, ge=0),
        c("expected_samples", DOUBLE, req=True, ge=0), _frac("missing_fraction", "share of raw samples lost"),
        c("longest_gap_s", DOUBLE, "s", "the longest time without a sample inside the segment, beyond one interval "
          "(one long hole: the clock jumped or the recording paused; many short ones: dropped packets)", ge=0)),
        unique=("recording_id", "segment_id")),
    Table("step_length_walks", "one row per walk of known length, pattern and q", (
        c("calibration_group", VARCHAR, req=True), _id(), c("segment_id", VARCHAR, req=True),
        c("pattern", VARCHAR, req=True, values=PATTERNS), c("q", DOUBLE, "1", req=True, gt=0),
        c("walked_distance_m", DOUBLE, "m", req=True, gt=0),
        c("sum_pq", DOUBLE, doc="Σ p^q (eq. 14–15); NULL when no step was detected in the walk", gt=0),
        c("n_steps", BIGINT, req=True, ge=0), _frac("missing_fraction"),
        c("calibration", BOOLEAN, doc="false when more than [steps] max_missing_calibration of the samples are missing, "
          "the count is off the walk's true_steps by more than [steps] max_count_error_calibration (or, with no true "
          "count, the cadence check doubts it beyond its resolution: step_cadence), or no step was detected",
          req=True),
        c("reason", VARCHAR, doc="why the walk does not calibrate (dropped packets, a clock jump, miscounted or doubtful count, no step detected)")),
        unique=("recording_id", "segment_id", "pattern", "q")),
    Table("step_length_models", "K per calibration group (and `(pooled)`: every calibration walk, one K), pattern "
          "and q (eq. 14–16); the best of 24 on the same walks is optimistic: see step_length_groups", (
        c("calibration_group", VARCHAR, req=True), c("pattern", VARCHAR, req=True, values=PATTERNS),
        c("q", DOUBLE, "1", req=True, gt=0), c("K", DOUBLE, "m per unit of p^q", "eq. 14", req=True, gt=0),
        c("rel_error_in_sample", DOUBLE, "1", "eq. 16", ge=0), c("rel_error_loo", DOUBLE, "1", "leave-one-walk-out", ge=0),
        c("mean_rel_error_loo", DOUBLE, "1", ge=0), c("n_walks", BIGINT, doc="calibration walks", req=True, gt=0),
        c("n_walks_excluded", BIGINT, doc="walks that do not calibrate: dropped packets, no step detected", req=True,
          ge=0), c("total_m", DOUBLE, "m", req=True, gt=0),
        c("rank", BIGINT, doc="by rel_error_loo", req=True, ge=1),
        c("shared_rank", BIGINT, doc="the form's rank by every group's leave-one-out error, pooled", ge=1),
        c("selected", BOOLEAN, doc="a model the group's distances and tracks average ([step_length]; below "
          "min_group_walks walks the forms that (pooled) selects, with the group's own K)"),
        c("few_walks", BOOLEAN, doc="fewer than 3 calibration walks")),
        unique=("calibration_group", "pattern", "q")),
    Table("step_length_honest", "selection-honest distance of every walk of known length (nested leave-one-walk-out)", (
        c("recording_id", VARCHAR, req=True), c("segment_id", VARCHAR, req=True), c("calibration_group", VARCHAR, req=True),
        c("model_group", VARCHAR, doc="where the models are ranked: the group, or (pooled) below [step_length] "
                                      "min_group_walks", req=True),
        c("k_group", VARCHAR, doc="whose walks fit K: the group when it has another calibration walk, else (pooled)",
          req=True),
        c("calibration", BOOLEAN, req=True), c("n_group_walks", BIGINT, doc="calibration walks of the group", ge=0),
        c("true_m", DOUBLE, "m", req=True, gt=0),
        c("estimated_m_selection_honest", DOUBLE, "m", "models chosen and K fitted without this walk", ge=0),
        c("rel_error_selection_honest", DOUBLE, "1", "estimated / true − 1", ge=-1),
        c("models", VARCHAR, doc="the p^q models averaged"), c("few_walks", BOOLEAN, req=True), c("note", VARCHAR)),
        unique=("recording_id", "segment_id")),
    Table("step_length_groups", "distance error to expect on a new walk, per calibration group", (
        c("calibration_group", VARCHAR, req=True), c("model_group", VARCHAR), c("models", VARCHAR),
        c("n_walks", BIGINT, doc="calibration walks", req=True, ge=0),
        c("n_walks_excluded", BIGINT, doc="walks that do not calibrate: dropped packets, no step detected", req=True, ge=0),
        c("rel_error_selection_honest", DOUBLE, "1", "Σ|ŝ − s| / Σ s of the nested estimates (eq. 16)", ge=0),
        c("mean_rel_error_selection_honest", DOUBLE, "1", "mean |estimated/true − 1|", ge=0),
        c("max_rel_error_selection_honest", DOUBLE, "1", ge=0),
        c("rel_error_loo_best", DOUBLE, "1", "leave-one-walk-out of the rank-1 model: optimistic", ge=0),
        c("rel_error_in_sample_best", DOUBLE, "1", ge=0), c("n_walks_not_estimated", BIGINT, req=True, ge=0),
        c("few_walks", BOOLEAN, req=True), c("warning", VARCHAR, doc="fewer than 3 calibration walks: errors not measurable")),
        unique=("calibration_group",)),
    Table("distance_estimates", "walked distance estimated by every model (eq. 15)", (
        _id(), c("segment_id", VARCHAR, req=True), c("calibration_group", VARCHAR, req=True),
        c("pattern", VARCHAR, req=True, values=PATTERNS), c("q", DOUBLE, "1", req=True, gt=0),
        c("n_steps", BIGINT, req=True, ge=0), c("true_m", DOUBLE, "m", req=True, gt=0),
        c("estimated_m", DOUBLE, "m", "eq. 15", ge=0),
        c("estimated_m_loo", DOUBLE, "m", "K fitted without this walk", ge=0),
        c("calibration", BOOLEAN, req=True), _frac("missing_fraction"), c("rank", BIGINT, ge=1),
        c("reason", VARCHAR, doc="why the walk does not calibrate, or why there is no estimate (no step detected, "
          "no calibration walk in the group)")),
        unique=("recording_id", "segment_id", "pattern", "q")),
    Table("trajectory_steps", "what each track step is made of: step length (the mean of the group's selected "
          "models), heading and start point", (
        _id(), c("step_index", BIGINT, req=True, ge=0), c("t_s", DOUBLE, "s", req=True),
        c("heading_rad", DOUBLE, "rad", req=True), c("step_length_m", DOUBLE, "m", req=True, ge=0),
        c("x0_m", DOUBLE, "m", "start point", req=True), c("y0_m", DOUBLE, "m", "start point", req=True),
        c("model_pattern", VARCHAR, doc="p of one model, or the p^q models averaged", req=True),
        c("model_q", DOUBLE, "1", "NULL when several models are averaged", gt=0)),
        unique=("recording_id", "step_index")),
    Table("trajectory", "PDR track per step (eq. 19, pipeline.signal.heading.propagate), step length the mean "
          "of the group's selected models", (
        _id(), c("step_index", BIGINT, req=True, ge=0), c("t_s", DOUBLE, "s", req=True),
        c("heading_rad", DOUBLE, "rad", req=True), c("step_length_m", DOUBLE, "m", req=True, ge=0),
        c("x_m", DOUBLE, "m", req=True), c("y_m", DOUBLE, "m", req=True),
        c("model_pattern", VARCHAR, doc="p of one model, or the p^q models averaged", req=True),
        c("model_q", DOUBLE, "1", "NULL when several models are averaged", gt=0)),
        unique=("recording_id", "step_index")),
    Table("closure", "loop closure error of each track", (
        _id(), c("segment_id", VARCHAR, req=True), c("n_steps", BIGINT, req=True, gt=0),
        c("first_step_index", BIGINT, doc="the walk's first and last step in trajectory (its start point is the "
          "position before the first)", req=True, ge=0),
        c("last_step_index", BIGINT, req=True, ge=0),
        c("walked_distance_m", DOUBLE, "m", gt=0), c("pdr_distance_m", DOUBLE, "m", ge=0),
        c("returns_to_start", BOOLEAN, doc="from segments; closure and turn are errors only when true"),
        c("closure_m", DOUBLE, "m", "NULL unless the walk returns to its start (and its heading is known throughout: "
          "see reason)", ge=0),
        c("closure_rel", DOUBLE, "1", "fraction of walked distance; NULL when closure_m is", ge=0),
        c("turn_deg", DOUBLE, "°", "median heading of the last ⌊n/4⌋ steps minus that of the first ⌊n/4⌋ "
                                   "(at least one; +° = left); NULL when closure_m is"),
        c("reason", VARCHAR, doc="why closure and turn are NULL")),
        unique=("recording_id", "segment_id")),
    Table("allan", "Allan deviation curves (eq. 1)", (
        _id(), c("sensor", VARCHAR, req=True, values=SENSORS), c("axis", VARCHAR, req=True, values=AXES),
        c("method", VARCHAR, req=True, values=("overlapping", "non_overlapping")),
        c("tau_s", DOUBLE, "s", req=True, gt=0), c("adev", DOUBLE, _GU, req=True, ge=0),
        c("adev_lo", DOUBLE, _GU, ge=0), c("adev_hi", DOUBLE, _GU, ge=0), c("n_clusters", BIGINT, doc="terms averaged: N − 2m + 1 overlapping differences, "
                                                     "⌊N/m⌋ − 1 non-overlapping (m = τ × rate samples)", req=True, gt=0),
        c("edf", DOUBLE, doc="equivalent degrees of freedom", gt=0),
        c("noise_alpha", BIGINT, doc="identified power-law noise type", ge=-2, le=2),
        c("interval_skew", DOUBLE, "1", "third-cumulant factor of the adev interval, 1 = chi-squared", gt=0),
        c("edf_source", VARCHAR, doc="edf from the data's own differences or from the noise model", values=("measured", "model")),
        c("fit_adev", DOUBLE, _GU, "the fitted noise model at tau_s", ge=0),
        _frac("periodic_share", "of the Allan variance at tau_s, explained by narrow lines of the spectrum "
              "(a sinusoid, vibration); above [allan] periodic_share_max the tau is left out of the noise terms")),
        unique=("recording_id", "sensor", "axis", "method", "tau_s")),
    Table("noise_parameters", "noise terms of a static recording per sensor axis (chapter 2.1–2.2, Table 1)", (
        _id(), c("sensor", VARCHAR, req=True, values=SENSORS), c("axis", VARCHAR, req=True, values=AXES),
        c("white_noise", DOUBLE, "rad/s/√Hz or m/s²/√Hz", ge=0),
        c("bias_instability", DOUBLE, _GU, "flat ADEV / 0.664", ge=0),
        c("rate_random_walk", DOUBLE, "rad/s/√s or m/s²/√s", ge=0),
        c("grade", VARCHAR, values=GRADES), c("warnings", VARCHAR)),
        unique=("recording_id", "sensor", "axis"),
        extra=(*_noise_ci("white_noise", "rad/s/√Hz or m/s²/√Hz"), *_noise_ci("bias_instability", _GU),
               c("tau_bias_instability_s", DOUBLE, "s", ge=0),
               *_noise_ci("rate_random_walk", "rad/s/√s or m/s²/√s"),
               c("fit_quantization", DOUBLE), c("fit_white_noise", DOUBLE), c("fit_white_noise_lo", DOUBLE),
               c("fit_white_noise_hi", DOUBLE), c("fit_bias_instability", DOUBLE), c("fit_bias_instability_lo", DOUBLE),
               c("fit_bias_instability_hi", DOUBLE), c("fit_rate_random_walk", DOUBLE),
               c("fit_rate_random_walk_lo", DOUBLE), c("fit_rate_random_walk_hi", DOUBLE), c("fit_ramp", DOUBLE),
               c("fit_gm_sigma", DOUBLE), c("fit_gm_tau_s", DOUBLE, "s"), c("fit_rel_rms_residual", DOUBLE, "1"),
               c("fit_max_rel_residual", DOUBLE, "1"), c("fit_chi2_per_dof", DOUBLE),
               c("record_length_s", DOUBLE, "s"), c("required_record_length_s", DOUBLE, "s"),
               c("white_noise_datasheet", DOUBLE), c("white_noise_unit", VARCHAR),
               c("bias_instability_datasheet", DOUBLE), c("bias_instability_unit", VARCHAR),
               c("rate_random_walk_datasheet", DOUBLE), c("rate_random_walk_unit", VARCHAR),
               c("grade_reason", VARCHAR),
               c("grade_basis", VARCHAR, values=("measured", "bound", "extrapolation", "bound, extrapolation")),
               c("white_noise_extrapolated", BOOLEAN),
               c("periodic_hz", DOUBLE, "Hz", "the spectral line (periodic disturbance) holding most of the Allan "
                 "variance at the taus left out of the noise terms; NULL: none", gt=0),
               c("periodic_rms", DOUBLE, _GU, "rms of that line", ge=0))),
    Table("error_model_fits", "bias models fitted to a static recording (GM, AR(p), eq. 3–5)", (
        _id(), c("sensor", VARCHAR, req=True, values=SENSORS), c("axis", VARCHAR, req=True, values=AXES),
        c("block_s", DOUBLE, "s", gt=0), c("model", VARCHAR, req=True), c("parameter", VARCHAR, req=True),
        c("value", DOUBLE, doc="in unit"), c("unit", VARCHAR), c("log_likelihood", DOUBLE), c("aic", DOUBLE),
        c("n", BIGINT, ge=0),
        c("note", VARCHAR, doc="why a gauss_markov / random_walk fit does not resolve the bias drift at this "
          "block length (correlation time under 3 blocks); NULL when it does")),
        unique=("recording_id", "sensor", "axis", "model", "parameter")),
    Table("static_intervals", "long static stretches found in a recording", (
        _id(), c("start_s", DOUBLE, "s", req=True), c("end_s", DOUBLE, "s", req=True))),
    Table("noise_budget", "the PDR error budget implied by a static recording's measured gyro noise terms", (
        _id(), c("gyro_axis", VARCHAR, req=True, values=AXES), c("source", VARCHAR, req=True),
        c("grade", VARCHAR, doc="NULL: measured noise terms", values=GRADES), *_BUDGET),
        unique=("recording_id", "gyro_axis", "duration_s")),
    Table("table2_accel_scale_effect", "chapter Table 2 by simulation: step-length error of an accelerometer scale error", (
        c("function", VARCHAR, req=True), c("q", DOUBLE, "1", req=True, gt=0),
        c("step_length_error_pct", DOUBLE, "%", req=True)), unique=("function",)),
    Table("table2_by_pattern", "Table 2 for every pattern", (
        c("pattern", VARCHAR, req=True, values=PATTERNS), c("function", VARCHAR, req=True),
        c("q", DOUBLE, "1", req=True, gt=0), c("step_length_error_pct", DOUBLE, "%", req=True)),
        unique=("pattern", "function")),
    Table("table3_gyro_bias_effect", "chapter Table 3 by simulation: time until a gyro bias breaks a PDR limit", (
        c("grade", VARCHAR, req=True, values=GRADES), c("bias_instability_deg_h", DOUBLE, "°/h", req=True, gt=0),
        c("time_to_2pct_s", DOUBLE, "s", gt=0), c("time_to_3pct_s", DOUBLE, "s", gt=0),
        c("time_to_3deg_s", DOUBLE, "s", gt=0)), unique=("grade",)),
    Table("table4_gyro_scale_effect", "chapter Table 4 by simulation: effect of a gyro scale factor error", (
        c("grade", VARCHAR, req=True, values=GRADES), c("scale_factor_error_pct", DOUBLE, "%", req=True),
        c("heading_error_deg", DOUBLE, "°", req=True), c("relative_position_error_pct", DOUBLE, "%", req=True)),
        unique=("grade",)),
    Table("pdr_error_budget", "Monte Carlo PDR error budget per grade", (
        c("source", VARCHAR, req=True), c("grade", VARCHAR, req=True, values=GRADES), *_BUDGET),
        unique=("source", "grade", "duration_s")),
    Table("fig3_series", "Fig. 3 data: white noise, random walk (eq. 4) and Gauss–Markov (eq. 3) from one driving noise", (
        c("sample", BIGINT, req=True, ge=0), c("white_noise", DOUBLE, "σ_η", req=True),
        c("random_walk", DOUBLE, "σ_η", req=True), c("gauss_markov", DOUBLE, "σ_η", req=True)),
        unique=("sample",)),
    Table("fig8_series", "Fig. 8 data: consumer gyro bias, walking along +x, per step", (
        c("t_s", DOUBLE, "s", "step end", req=True), c("heading_error_deg", DOUBLE, "°", req=True),
        c("x_true_m", DOUBLE, "m", req=True), c("y_true_m", DOUBLE, "m", req=True),
        c("x_est_m", DOUBLE, "m", req=True), c("y_est_m", DOUBLE, "m", req=True),
        c("relative_position_error_pct", DOUBLE, "%", req=True, ge=0)),
          unique=("t_s",)),
    Table("fig9_series", "Fig. 9 data: 1 % gyro scale factor error, 180° turn then walking, per step", (
        c("t_s", DOUBLE, "s", "step end", req=True), c("heading_error_deg", DOUBLE, "°", req=True),
        c("x_true_m", DOUBLE, "m", req=True), c("y_true_m", DOUBLE, "m", req=True),
        c("x_est_m", DOUBLE, "m", req=True), c("y_est_m", DOUBLE, "m", req=True),
        c("relative_position_error_pct", DOUBLE, "%", req=True, ge=0)),
          unique=("t_s",)),
    Table("fig9_heading", "Fig. 9a data: heading error at every gyro sample", (
        c("t_s", DOUBLE, "s", req=True), c("heading_error_deg", DOUBLE, "°", req=True)),
        unique=("t_s",)),
    Table("window_features", "features of chapter 4.2 per analysis window", (
        _id(), c("window_start_s", DOUBLE, "s", req=True), c("window_end_s", DOUBLE, "s", req=True),
        c("label", VARCHAR, doc="from the manifest; NULL when unlabelled or mixed"),
        c("straddles", BOOLEAN, doc="the window covers two labels")),
        unique=("recording_id", "window_start_s"),
        extra=(c("n_samples", BIGINT, ge=0), c("acc_var_m2s4", DOUBLE, "(m/s²)²", ge=0),
               c("acc_std_ms2", DOUBLE, "m/s²", ge=0), c("acc_range_ms2", DOUBLE, "m/s²", ge=0),
               c("peak_freq_hz", DOUBLE, "Hz", ge=0), c("peak_amp_ms2", DOUBLE, "m/s²"),
               c("peak_slope_db_hz", DOUBLE, "dB/Hz"), c("peak_freq_change_hz", DOUBLE, "Hz"),
               c("band1_power_m2s4", DOUBLE, "(m/s²)²", ge=0), c("band2_power_m2s4", DOUBLE, "(m/s²)²", ge=0),
               c("band3_power_m2s4", DOUBLE, "(m/s²)²", ge=0), c("band4_power_m2s4", DOUBLE, "(m/s²)²", ge=0),
               c("peak_band_power_m2s4", DOUBLE, "(m/s²)²", ge=0), _frac("peak_power_fraction"),
               c("gyro_mean_rads", DOUBLE, "rad/s"), c("gyro_std_rads", DOUBLE, "rad/s", ge=0),
               c("gyro_range_rads", DOUBLE, "rad/s", ge=0))),
    Table("window_predictions", "out-of-sample predictions per window, model and scheme", (
        _id(), c("window_start_s", DOUBLE, "s", req=True), c("window_end_s", DOUBLE, "s", req=True),
        c("model", VARCHAR, req=True, values=MODELS),
        c("scheme", VARCHAR, doc="applied: trained on every labelled window, predicting unlabelled ones", req=True,
          values=SCHEMES),
        c("fold", BIGINT), c("true_label", VARCHAR), c("predicted_label", VARCHAR), _frac("posterior"),
        c("rejected", BOOLEAN, doc="maximum posterior below [classify] reject_threshold, or outside_classes",
          req=True),
        c("outside_classes", BOOLEAN, doc="applied: the window resembles none of the trained classes "
          "([classify] novelty_level), so it gets no motion mode; null for the evaluation schemes")),
        unique=("recording_id", "window_start_s", "model", "scheme")),
    Table("classifier_evaluation", "accuracy per model and scheme", (
        c("model", VARCHAR, req=True, values=MODELS), c("scheme", VARCHAR, req=True, values=SCHEMES),
        _frac("accuracy"), _frac("balanced_accuracy"), _frac("coverage"), _frac("reject_threshold"),
        _frac("accuracy_accepted"), _frac("balanced_accuracy_accepted"), c("n_windows", BIGINT, ge=0),
        c("n_recordings", BIGINT, ge=0), c("n_folds", BIGINT, ge=0), c("features", VARCHAR),
        c("reason", VARCHAR, doc="why the metrics are NULL: the model could not be fitted in a fold")),
        unique=("model", "scheme")),
    Table("reject_curve", "coverage and accuracy against the rejection threshold", (
        c("model", VARCHAR, req=True, values=MODELS), c("scheme", VARCHAR, req=True, values=SCHEMES),
        _frac("threshold", req=True), _frac("coverage"), c("n_accepted", BIGINT, ge=0),
        _frac("accuracy_accepted"), _frac("balanced_accuracy_accepted")),
        unique=("model", "scheme", "threshold")),
    Table("lda_projection", "windows projected on the two best linear discriminant directions (Fig. 12), "
          "fitted on the labelled windows with the run's [classify] parameters", (
        _id(), c("window_start_s", DOUBLE, "s", req=True), c("label", VARCHAR),
        c("ld1", DOUBLE, "1", "first discriminant (standardised units)", req=True),
        c("ld2", DOUBLE, "1", "second discriminant; NaN with two classes")),
        unique=("recording_id", "window_start_s")),
    Table("confusion", "confusion matrices of the out-of-sample predictions", (
        c("model", VARCHAR, req=True, values=MODELS), c("scheme", VARCHAR, req=True, values=SCHEMES),
        c("true_label", VARCHAR, req=True), c("predicted_label", VARCHAR, req=True, doc="the most probable label"),
        c("n", BIGINT, doc="windows classified (maximum posterior at least reject_threshold)", req=True, ge=0),
        c("n_rejected", BIGINT, doc="windows left unclassified (below reject_threshold); n + n_rejected over a "
          "true label's row: every window of it, as balanced_accuracy counts them", req=True, ge=0)),
        unique=("model", "scheme", "true_label", "predicted_label")),
    Table("stage_timings", "wall-clock time and peak memory of every stage of the latest run", (
        c("run_id", VARCHAR, req=True), c("phase", VARCHAR, req=True, values=("run", "recording", "set")),
        c("stage", VARCHAR, req=True), c("recording_id", VARCHAR, doc="null outside the per-recording phase"),
        c("seconds", DOUBLE, "s", "wall clock", req=True, ge=0),
        c("max_rss_mb", DOUBLE, "MB", "peak resident memory of the process that ran the stage, up to its end", ge=0))),
    Table("checks", "the contract's rules and sql/checks/*.sql, evaluated at the end of the run", (
        c("rule", VARCHAR, doc="rule name", req=True), c("table_name", VARCHAR),
        c("n_failing", BIGINT, doc="rows that break the rule", req=True, ge=0),
        c("example", VARCHAR, doc="the first failing rows")),
        unique=("rule",)),
)

#: Columns renamed to the project's one spelling of a unit (m/s² is ``_ms2``, m/s³ ``_ms3``):
#: table -> {old name: new name}. Until the release after 0.1 such a table keeps a copy of the
#: column under its old name (declared in the contract after the others; :func:`conform` makes it),
#: so that SQL written against the old names keeps working meanwhile.
RENAMED_COLUMNS: dict[str, dict[str, str]] = {
    t: {"level_mps2": "level_ms2", "peak_height_mps2": "peak_height_ms2", "rise_rate_mps3": "rise_rate_ms3"}
    for t in ("steps", "pdr_steps")}


def _with_old_names(t: Table) -> Table:
    renamed = RENAMED_COLUMNS.get(t.name, {})
    cols = {col.name: col for col in t.columns}
    old = tuple(replace(cols[new], name=old_name, doc=f"old name of {new}, kept until the release after 0.1",
                                    not_null=False, accepted=(), ge=None, gt=None, le=None)
                for old_name, new in renamed.items())
    return replace(t, columns=t.columns + old) if old else t


TABLES = tuple(_with_old_names(t) for t in TABLES)
BY_NAME: dict[str, Table] = {t.name: t for t in TABLES}


#: Columns that record how one run went rather than its results (they change on a re-run that
#: changes nothing else): left out of the equal-results comparisons and of the report pages' keys;
#: only run.md shows them (tables `runs` and `stage_timings` are such records as a whole).
PER_RUN_COLUMNS = {"recordings": ("reused", "processed_at", "processing_s")}
#: The tables that are the record of the runs themselves (history, times), not their results.
RUN_RECORD_TABLES = ("runs", "stage_timings")


def table(name: str) -> Table:
    return BY_NAME[name]


def _q(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _lit(value: str) -> str:
    return "'" + value.replace("'", "''") + "'"


def empty_table_sql(name: str) -> str:
    """``create or replace table`` of the contract's columns, no rows."""
    cols = ", ".join(f"{_q(col.name)} {col.type}" for col in table(name).all_columns)
    return f"create or replace table {_q(name)} ({cols})"


def conform(con, name: str) -> None:
    """Give table ``name`` every contract column it lacks (NULL) and the contract's types and order.

    A per-recording table built from Parquet files lacks a column when no recording produced it
    (``heading_rad`` without a gyro), and a column pandas saw only as NULL has no type. Columns the
    contract does not know are kept at the end (the checks report them).
    """
    t = table(name)
    have = {r[0]: r[1] for r in con.execute(f"describe {_q(name)}").fetchall()}
    select = []
    renamed = RENAMED_COLUMNS.get(name, {})
    for col in t.all_columns:
        if col.name in have:
            expr = _q(col.name) if have[col.name] == col.type else f"cast({_q(col.name)} as {col.type})"
        elif col.name in renamed:  # the old name of a renamed column: a copy of the new one
            expr = f"cast({_q(renamed[col.name])} as {col.type})"
        else:
            expr = f"cast(null as {col.type})"
        select.append(f"{expr} as {_q(col.name)}")
    known = {col.name for col in t.all_columns}
    select += [_q(n) for n in have if n not in known]
    if list(have) == [col.name for col in t.all_columns] and all(have[col.name] == col.type for col in t.all_columns):
        return
    con.execute(f"create or replace table {_q(name)} as select {', '.join(select)} from {_q(name)}").fetchall()


def _range_sql(col: Column) -> str | None:
    parts = []
    if col.ge is not None:
        parts.append(f"{_q(col.name)} < {col.ge!r}")
    if col.gt is not None:
        parts.append(f"{_q(col.name)} <= {col.gt!r}")
    if col.le is not None:
        parts.append(f"{_q(col.name)} > {col.le!r}")
    if not parts:
        return None
    nan = f" and not isnan({_q(col.name)})" if col.type == DOUBLE else ""
    return f"{_q(col.name)} is not null{nan} and ({' or '.join(parts)})"


def _bounds(col: Column) -> str:
    lo = f">= {col.ge:g}" if col.ge is not None else (f"> {col.gt:g}" if col.gt is not None else "")
    hi = f"<= {col.le:g}" if col.le is not None else ""
    return " and ".join(p for p in (lo, hi) if p)


def row_rules(t: Table) -> list[tuple[str, str]]:
    """(check name, condition a breaking row meets) for every column rule of one table."""
    out = []
    for col in t.all_columns:
        if col.not_null:
            out.append((f"{t.name}.{col.name} not null", f"{_q(col.name)} is null"))
        if col.accepted:
            values = ", ".join(_lit(v) for v in col.accepted)
            out.append((f"{t.name}.{col.name} in ({', '.join(col.accepted)})",
                        f"{_q(col.name)} is not null and {_q(col.name)} not in ({values})"))
        cond = _range_sql(col)
        if cond:
            out.append((f"{t.name}.{col.name} {_bounds(col)}", cond))
    return out


def row_checks(t: Table) -> list[tuple[str, str]]:
    """(check name, select of the rows that break it) for every rule of one table."""
    src = _q(t.name)
    out = [(name, f"select * from {src} where {cond}") for name, cond in row_rules(t)]
    if t.unique:
        key = ", ".join(_q(k) for k in t.unique)
        out.append((f"{t.name} unique ({', '.join(t.unique)})",
                    f"select {key}, count(*) as n from {src} group by all having count(*) > 1"))
    return out


def schema_problems(con) -> list[tuple[str, str, str]]:
    """(check name, table, problem) for every table or column that differs from the contract."""
    have: dict[str, dict[str, str]] = {}
    for tname, cname, ctype in con.execute(
            "select table_name, column_name, data_type from information_schema.columns "
            "where table_schema = 'main' order by table_name, ordinal_position").fetchall():
        have.setdefault(tname, {})[cname] = ctype
    out = []
    for t in TABLES:
        if t.name == "checks":
            continue
        cols = have.get(t.name)
        if cols is None:
            out.append((f"{t.name} exists", t.name, "table missing"))
            continue
        for col in t.all_columns:
            if col.name not in cols:
                out.append((f"{t.name}.{col.name} exists", t.name, "column missing"))
            elif cols[col.name] != col.type:
                out.append((f"{t.name}.{col.name} is {col.type}", t.name, f"column is {cols[col.name]}"))
        for extra in sorted(set(cols) - {col.name for col in t.all_columns}):
            out.append((f"{t.name}.{extra} declared", t.name, "column not in pipeline/schema.py"))
    for extra in sorted(set(have) - set(BY_NAME)):
        out.append((f"{extra} declared", extra, "table not in pipeline/schema.py"))
    return out


def sql_checks(folder=None) -> list[tuple[str, str]]:
    """(name, select) of the hand-written cross-table rules ``sql/checks/*.sql``."""
    from pipeline import db as dbm

    folder = folder or dbm.sql_dir() / "checks"
    return [(f"sql/checks/{p.name}", dbm.read_sql(p)) for p in sorted(folder.glob("*.sql"))]


def _sql_inputs(sql: str) -> tuple[str, ...]:
    from pipeline.stages import sql_inputs

    return sql_inputs(sql)


def evaluate_checks(con, folder=None, only: tuple[str, ...] | None = None) -> list[dict]:
    """Run every check against the database: the contract (columns, types, row rules) and sql/checks.

    Returns one dict per check (``check``, ``table_name``, ``n_failing``, ``example``); a rule on a
    table that is missing or lacks a column is reported by the schema check, not run. With
    ``only`` (table names), just the checks of those tables and the sql/checks that read one of them.
    """
    import duckdb

    problems = [p for p in schema_problems(con) if only is None or p[1] in only]
    out: list[dict] = [{"rule": name, "table_name": tname, "n_failing": 1, "example": problem}
                       for name, tname, problem in problems]
    broken = {(tname, name.split(" ")[0].split(".")[-1]) for name, tname, _ in problems}
    present = {r[0] for r in con.execute("select table_name from information_schema.tables").fetchall()}
    rules: list[tuple[str, str | None, str]] = []
    counts: dict[str, int] = {}  # rule -> rows breaking it, for the column rules: one scan per table
    for t in TABLES:
        if t.name == "checks" or t.name not in present or (only is not None and t.name not in only):
            continue
        rules += [(name, t.name, sql) for name, sql in row_checks(t)]
        usable = [(name, cond) for name, cond in row_rules(t)
                  if (t.name, name.split(" ")[0].split(".")[-1]) not in broken]
        if usable:
            exprs = ", ".join(f"count(*) filter (where {cond})" for _, cond in usable)
            try:
                row = con.execute(f"select {exprs} from {_q(t.name)}").fetchone()
            except duckdb.Error:
                continue  # each rule is run alone below, and says which one cannot run
            counts.update({name: int(n) for (name, _), n in zip(usable, row or (), strict=True)})
    rules += [(name, None, sql) for name, sql in sql_checks(folder)
              if only is None or set(_sql_inputs(sql)) & set(only)]
    for name, tname, sql in rules:
        try:
            n = counts[name] if name in counts else int(con.execute(f"select count(*) from ({sql})").fetchone()[0])
            failing = con.execute(f"select * from ({sql}) limit 3").fetchdf() if n else None
        except duckdb.Error as exc:
            column = name.split(" ")[0].split(".")[-1]
            if tname is not None and (tname, column) in broken:
                continue  # the schema check already reports the missing or mistyped column
            out.append({"rule": name, "table_name": tname, "n_failing": 1,
                        "example": f"the check could not run: {str(exc).splitlines()[0]}"})
            continue
        example = failing.head(3).to_csv(index=False).strip().replace("\n", " / ") if failing is not None else None
        out.append({"rule": name, "table_name": tname, "n_failing": n, "example": example})
    return out


def write_checks(con, folder=None, only: tuple[str, ...] | None = None) -> int:
    """Evaluate the checks, store them in table ``checks`` and return how many rules are broken.

    With ``only`` (table names; the database's other tables are as when its `checks` were
    written), the checks of those tables are evaluated again and the other rows of `checks` kept.
    """
    import pandas as pd

    from pipeline import db as dbm

    rows = evaluate_checks(con, folder, only)
    columns = [col.name for col in table("checks").columns]
    frame = pd.DataFrame(rows, columns=columns)
    if only is not None:  # the rows of the rules evaluated again replace theirs, in their place
        old = con.execute("select * from checks").fetchdf()[columns]
        new = {r["rule"]: r for r in rows}
        evaluated = set(new) | {name for name, sql in sql_checks(folder) if set(_sql_inputs(sql)) & set(only)}
        merged = [new.pop(r["rule"]) if r["rule"] in new else r for r in old.to_dict("records")
                  if r["rule"] in new or (r["rule"] not in evaluated and r["table_name"] not in only)]
        frame = pd.DataFrame(merged + list(new.values()), columns=columns)
    dbm.create_from_frame(con, "checks", frame)
    return int((frame["n_failing"] > 0).sum())


# ---------------------------------------------------------------------------------------------
# README
# ---------------------------------------------------------------------------------------------

README_BEGIN = "<!-- tables: generated from pipeline/schema.py by `python -m pipeline.schema`; do not edit -->"
README_END = "<!-- end of tables -->"


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def _col_md(col: Column) -> str:
    notes = [n for n in (col.unit, col.doc) if n]
    if col.accepted:
        notes.append("/".join(f"`{v}`" for v in col.accepted))
    return col.name + (f" ({'; '.join(notes)})" if notes else "")


def readme_tables() -> str:
    """The README's table list: one row per public table, columns with units and meanings."""
    lines = ["| table | columns (units) |", "|---|---|"]
    for t in TABLES:
        cols = ", ".join(_col_md(col) for col in t.columns)
        if t.extra:
            cols += f"; and {len(t.extra)} more: " + ", ".join(col.name for col in t.extra)
        lines.append(f"| `{t.name}` | {_md(t.doc)}: {_md(cols)} |")
    return "\n".join(lines)


def readme_block() -> str:
    return f"{README_BEGIN}\n{readme_tables()}\n{README_END}"


def replace_readme_block(text: str) -> str:
    """``text`` (the README) with its generated table list brought up to date."""
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f"README has no generated table block ({README_BEGIN!r} … {README_END!r})")
    return text[:start] + readme_block() + text[end + len(README_END):]


if __name__ == "__main__":  # python -m pipeline.schema: rewrite README.md's table list
    from pathlib import Path

    readme = Path(__file__).resolve().parents[1] / "README.md"
    readme.write_text(replace_readme_block(readme.read_text(encoding="utf-8")), encoding="utf-8")
    print(f"updated the table list of {readme}")
