"""Parameters of the step detector (TOML section ``[steps]``) and the columns of its step table.

Pure Python: no file I/O.
"""
from __future__ import annotations

from dataclasses import dataclass

from pipeline.units import G0

LEVEL_MODES = ("running_median", "running_mean", "mean", "stationary", "fixed")
PATTERNS = ("p1", "p2", "p3", "p4", "p5", "p6")
Q_VALUES = (1.0, 1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0)


@dataclass(frozen=True)
class StepParams:
    """Parameters of :func:`detect_steps` (TOML section ``[steps]``).

    Attributes
    ----------
    level_mode : str
        Crossing level: ``running_mean`` (default), ``mean``, ``stationary`` or ``fixed``.
    level_window_s : float
        Length of the centred running mean for ``running_mean``, s (a few step periods).
    level_fixed_ms2 : float
        Level for ``fixed``, m/s² (9.80665 is the chapter's plain g-crossing).
    stationary_std_ms2 : float
        A 1 s window whose norm standard deviation is below this is stationary, m/s²
        (``stationary`` mode; also used to find the static norm reported as diagnostics).
    min_peak_height_ms2 : float
        Absolute floor of the peak height above the crossing level, m/s².
    peak_height_rel : float
        Peak height must also exceed this × the local robust amplitude (standard deviation of the
        norm over ``amplitude_window_s``), dimensionless.
    min_rise_rate_ms3 : float
        Absolute floor of the largest rise rate of the norm between the crossing and the peak, m/s³.
    amplitude_window_s : float
        Window of the local amplitude estimate, s.
    peak_search_s : float
        The peak is searched up to the next downward crossing, at most this long after the
        upward crossing, s.
    max_above_s : float
        A step's norm oscillates: after the upward crossing it must fall back below the level
        within this time, s (rejects the crossing where the norm settles back to g when a walk
        stops; 0 disables).
    above_rel : float
        A slow step stays above the level longer: the limit ``max_above_s`` is raised to this ×
        the time since the previous upward crossing, dimensionless (0 disables; a walk's settling
        crossing comes soon after its last step, a slow step long after the previous one).
    edge_steps : bool
        A file cut out of a walk starts inside a step and ends inside another: count a step whose
        upward crossing came before the piece's first sample (the norm starts above the level,
        rising) and a last step whose norm has not fallen back below the level when the piece ends
        within ``max_above_s``, once its peak is in the piece (off by default: see README; ``bench/eval_edges.py``).
    min_step_interval_s : float
        Absolute minimum time between accepted crossings, s (≈ 0.25 s: 4 steps/s, a sprint).
    cadence_fraction : float
        The minimum interval is raised to this × the local median step interval (from a first
        pass), dimensionless; 0 disables the cadence-aware interval.
    cadence_window_s : float
        Window over which the local median step interval is taken, s.
    max_step_duration_s : float
        Maximum duration of a step, s (chapter 3.1 step 4).
    period_step_rel : float
        The longest step follows the walker's own step period: where the norm is periodic all
        through the interval between two starts, with the autocorrelation step period T there
        (:func:`~pipeline.signal.steps.bridging.local_step_period`), the interval is one step, and
        links the two starts into one bout, up to L = max(``max_step_duration_s``, this × T)
        (:func:`~pipeline.signal.steps.detect.interval_longest`); at a crossing, the limits on
        the step's time scale grow with the local L by L / ``max_step_duration_s``
        (``max_above_s``, the periodicity rule's longest lag): slow walking (0.4–1 steps/s) keeps
        its steps and its bouts, while a pause inside a walk, where the norm is not periodic or
        T is the walk's short period, still ends the bout, dimensionless (1.5: the bridging
        rule's ``bridge_ratio``, above which an interval holds more than one step); 0 disables.
    bout_gap_s : float
        Longest interval between two starts inside one walking bout, s: an interval above
        ``max_step_duration_s`` still links two starts when it is at most this and keeps the
        rhythm of a neighbouring interval (:func:`bout_links`), so that slow walking (0.4–1
        steps/s) and a placement that shows only every stride keep their bouts; a value at or
        below ``max_step_duration_s`` disables the rule.
    bout_rhythm : float
        Largest ratio between neighbouring intervals that keeps one rhythm, dimensionless.
    bout_end_rel : float
        The last step of a walking bout is dropped when its peak height is below this × the
        bout's median peak height, dimensionless: when a walk stops, the norm settles back to
        g with a small upward crossing that is not a step (0 disables).
    min_bout_steps : int
        Steps come in walking bouts: a run of accepted starts whose consecutive intervals are all
        at most ``max_step_duration_s`` (or linked by ``bout_gap_s``) is kept only when it holds at least this many steps. Rejects isolated crossings from
        handling the device (putting a phone into a pocket); 1 disables the rule.
    min_periodicity : float
        Walking is periodic: a step start is kept only when the norm around it (minus the crossing
        level, over ``periodicity_window_s`` centred on it) correlates with itself shifted by one
        step or one stride at least this much — the largest normalised autocorrelation over lags
        ``periodicity_min_lag_s`` … 2 × ``max_step_duration_s``, dimensionless in [0, 1); rejects
        the crossings of handling a phone before and after a walk; 0 disables.
    periodicity_window_s : float
        Length of the window of that autocorrelation, s (≥ a stride or two).
    periodicity_min_lag_s : float
        Shortest lag tried, s (above the correlation time of the low-passed norm, so that a
        smooth but aperiodic signal does not pass; a stride of two fast steps is still tried).
    stride_fill_max_sps : float
        A placement that shows the stride (pocket, hand, pushing something) gives one crossing per
        stride: the other foot's step is a bump below the crossing level. Where the local
        autocorrelation cadence (:func:`local_step_period`) says that an interval between two
        starts spans two or more step periods, the steps the crossings skipped are added
        (:func:`cadence_fill`, ``inferred``). The cadence reads a period as a stride only when
        that gives at most this many steps/s: walking, not a run, because a phone in the hand
        shows a step as a large and a small hump that would read as a stride at 2.5 steps/s and
        more, steps/s (2.2: the fast end of walking cadence; not tuned on the data); 0 disables.
    turn_steps : bool
        Steps in a turn are not periodic (a walker pivots or shuffles round): a start where the
        heading turns by ``bridge_turn_deg`` within ``periodicity_window_s`` (:func:`turning_mask`,
        needs a gyro) is exempt from ``min_periodicity``.
    turn_gap_s : float
        A walker turning round steps slowly and irregularly (pivot, pause, step): two starts that
        both lie in such a turn, with less than ``bridge_turn_deg`` turned between them, link into
        one bout when they are at most this far apart, without the rhythm rule
        (:func:`bout_links`, :func:`turn_steps`), and the activity between them is not taken as
        hidden steps (:func:`lost_steps`), s; 0 (the default) disables. 2.5 s is the slowest
        walking cadence the detector is for (0.4 steps/s): measured with
        ``bench/eval_generalise.py --set turn_gap_s=2.5``, it raises the held-out mobgap-lab
        daily-life event recall from 0.734 to 0.798 and brings the leave-HA002-out count error
        from 41.3 % to 21.5 % (mobgap daily MAPE 7.8 → 9.3 %), but it moves the grid's choice
        for the other sets, and Oxford held out goes from 1.10 % to 1.67 % (target ≤ 1.2 %), so
        it is off by default.
    extend_max_gap_s : float
        A walker starting, stopping or turning round steps slowly and irregularly, so the first
        and last steps of a bout fall outside the bout rules: a bout grows by a crossing up to
        this far beyond its first or last step whose step cycle correlates with the bout's own
        steps (:func:`extend_bouts`), s; 2.5 s is the slowest cadence the detector is for (0.4
        steps/s), not tuned on the data; 0 disables.
    extend_min_similarity : float
        Smallest correlation of such a crossing's step cycle with the mean cycle of its bout's
        steps (:func:`step_similarity`), dimensionless in (−1, 1].
    bridge_lost_steps : bool
        Infer the steps the norm cannot show (see :func:`lost_steps`): where two detected starts
        are more than ``bridge_ratio`` local step intervals apart and raw data are missing
        between them (dropped packets) or the heading turns by ``bridge_turn_deg`` (a U-turn),
        the missing steps are added (``inferred``); a detected step that lost more than
        ``bridge_min_gap_fraction`` of its samples gets its neighbours' patterns
        (``patterns_imputed``).
    bridge_ratio : float
        An interval counts as holding lost steps when it exceeds this × the local step interval.
    bridge_min_gap_fraction : float
        Missing raw data inside the interval must be at least this × the local step interval
        (a shorter gap cannot hide a step); also the share of a step's duration that must be
        missing for its patterns to be imputed, dimensionless.
    bridge_turn_deg : float
        Heading change inside an interval that marks a turn, degrees (needs a gyro).
    bridge_activity_rel : float
        An interval whose norm varies at least this × as much as the surrounding walking
        (standard deviation) holds steps too irregular to pass the periodicity rule, dimensionless;
        0 disables this case.
    bridge_max_s : float
        Longest interval between two detected starts that is bridged, s (a longer one may be a
        stop, not lost data).
    max_missing_calibration : float
        A walk of known length whose raw samples are missing (dropped packets) for more than this
        fraction of its duration does not calibrate: it is left out of the K fit (eq. 14) and of
        the model ranking, and gets an out-of-sample estimate like any new walk; 1 keeps all.
    max_count_error_calibration : float
        A walk of known length and known true step count whose detected count is off by more than
        this fraction of the true count (and by more than one step) does not calibrate either: its
        wrong count would set its group's K (eq. 14). Where the true count is known, it decides,
        not the cadence check's doubt (newuser6: a mobgap bout with 13 of 17 steps fitted K, one
        counted exactly but doubted by the cadence check did not).
    """

    level_mode: str = "running_mean"
    level_window_s: float = 2.0  # s
    level_fixed_ms2: float = G0  # m/s²
    stationary_std_ms2: float = 0.15  # m/s²
    min_peak_height_ms2: float = 0.15  # m/s²
    peak_height_rel: float = 0.2  # × local std of the norm
    min_rise_rate_ms3: float = 0.5  # m/s³
    amplitude_window_s: float = 4.0  # s
    peak_search_s: float = 0.5  # s
    max_above_s: float = 0.8  # s
    edge_steps: bool = False
    min_step_interval_s: float = 0.25  # s
    cadence_fraction: float = 0.6  # × local median step interval
    cadence_window_s: float = 10.0  # s
    max_step_duration_s: float = 1.0  # s
    period_step_rel: float = 0.0  # × local autocorrelation step period, longest step; 0 = off
    above_rel: float = 0.0  # × time since the previous upward crossing, 0 = off
    bout_gap_s: float = 1.0  # s, longest interval inside a walking bout
    bout_rhythm: float = 1.5  # largest ratio of neighbouring intervals in a slow bout
    bout_end_rel: float = 0.3  # × median peak height of the bout
    min_bout_steps: int = 4  # steps
    min_periodicity: float = 0.5  # normalised autocorrelation at a step or stride lag, 0 = off
    periodicity_window_s: float = 3.0  # s
    periodicity_min_lag_s: float = 0.5  # s
    stride_fill_max_sps: float = 2.2  # steps/s, fastest walking a stride reading may give; 0 = off
    turn_steps: bool = True
    turn_gap_s: float = 0.0  # s, longest slow step of a turn inside a bout (2.5 s = 0.4 steps/s); 0 = off
    extend_max_gap_s: float = 0.0  # s, a bout grows by steps this far beyond its ends; 0 = off
    extend_min_similarity: float = 0.7  # correlation with the bout's mean step cycle
    bridge_lost_steps: bool = True
    bridge_ratio: float = 1.5  # × local step interval
    bridge_min_gap_fraction: float = 0.25  # × local step interval
    bridge_turn_deg: float = 45.0  # degrees
    bridge_activity_rel: float = 0.5  # × local walking std of the norm, 0 = off
    bridge_max_s: float = 4.0  # s
    max_missing_calibration: float = 0.10  # fraction of the walk's samples
    max_count_error_calibration: float = 0.10  # fraction of the walk's true step count

    def __post_init__(self) -> None:
        if self.level_mode not in LEVEL_MODES:
            raise ValueError(f"level_mode must be one of {LEVEL_MODES}, got {self.level_mode!r}")
        positive = {
            "level_window_s": self.level_window_s,
            "level_fixed_ms2": self.level_fixed_ms2,
            "stationary_std_ms2": self.stationary_std_ms2,
            "amplitude_window_s": self.amplitude_window_s,
            "peak_search_s": self.peak_search_s,
            "min_step_interval_s": self.min_step_interval_s,
            "cadence_window_s": self.cadence_window_s,
            "max_step_duration_s": self.max_step_duration_s,
        }
        for name, value in positive.items():
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        for name in ("bout_end_rel", "max_above_s", "min_peak_height_ms2", "peak_height_rel", "min_rise_rate_ms3"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not (0.0 <= self.cadence_fraction < 1.0):
            raise ValueError(f"cadence_fraction must be in [0, 1), got {self.cadence_fraction}")
        if int(self.min_bout_steps) < 1:
            raise ValueError(f"min_bout_steps must be >= 1, got {self.min_bout_steps}")
        if not (0.0 <= self.min_periodicity < 1.0):
            raise ValueError(f"min_periodicity must be in [0, 1), got {self.min_periodicity}")
        if not self.periodicity_window_s > 0:
            raise ValueError(f"periodicity_window_s must be > 0 s, got {self.periodicity_window_s}")
        if not (0.0 < self.periodicity_min_lag_s < 2 * self.max_step_duration_s):
            raise ValueError(
                f"periodicity_min_lag_s must be > 0 and below 2 × max_step_duration_s "
                f"({2 * self.max_step_duration_s} s), got {self.periodicity_min_lag_s}"
            )
        if not self.bout_gap_s > 0 or not self.bout_rhythm > 1:
            raise ValueError(f"bout_gap_s must be > 0 s and bout_rhythm > 1, got {self.bout_gap_s}, {self.bout_rhythm}")
        if self.period_step_rel < 0:
            raise ValueError(f"period_step_rel must be >= 0 (0: off), got {self.period_step_rel}")
        if self.turn_gap_s < 0:
            raise ValueError(f"turn_gap_s must be >= 0 s (0: off), got {self.turn_gap_s}")
        if self.extend_max_gap_s < 0:
            raise ValueError(f"extend_max_gap_s must be >= 0 s (0: off), got {self.extend_max_gap_s}")
        if not (-1.0 < self.extend_min_similarity <= 1.0):
            raise ValueError(f"extend_min_similarity must be in (-1, 1], got {self.extend_min_similarity}")
        if self.stride_fill_max_sps < 0:
            raise ValueError(f"stride_fill_max_sps must be >= 0 steps/s (0: off), got {self.stride_fill_max_sps}")
        if not self.bridge_ratio > 1:
            raise ValueError(f"bridge_ratio must be > 1, got {self.bridge_ratio}")
        if not (0.0 < self.bridge_min_gap_fraction <= 1.0):
            raise ValueError(f"bridge_min_gap_fraction must be in (0, 1], got {self.bridge_min_gap_fraction}")
        if self.bridge_activity_rel < 0:
            raise ValueError(f"bridge_activity_rel must be >= 0, got {self.bridge_activity_rel}")
        if not self.bridge_turn_deg > 0:
            raise ValueError(f"bridge_turn_deg must be > 0 degrees, got {self.bridge_turn_deg}")
        if not self.max_count_error_calibration >= 0.0:
            raise ValueError(f"max_count_error_calibration must be >= 0, got {self.max_count_error_calibration}")
        if not (0.0 <= self.max_missing_calibration <= 1.0):
            raise ValueError(f"max_missing_calibration must be in [0, 1], got {self.max_missing_calibration}")
        if not self.bridge_max_s > 0:
            raise ValueError(f"bridge_max_s must be > 0 s, got {self.bridge_max_s}")
        if self.max_step_duration_s <= self.min_step_interval_s:
            raise ValueError(
                f"max_step_duration_s ({self.max_step_duration_s} s) must exceed "
                f"min_step_interval_s ({self.min_step_interval_s} s)"
            )


STEP_COLUMNS = (
    "step_index", "t_start_s", "t_end_s", "p1", "p2", "p3", "p4", "p5", "p6",
    "piece", "level_ms2", "peak_height_ms2", "rise_rate_ms3", "inferred", "patterns_imputed",
)
