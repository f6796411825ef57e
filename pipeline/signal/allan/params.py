"""Parameters of the Allan stage and the constants shared by its modules."""
from __future__ import annotations

import math
from dataclasses import dataclass

#: Probability content of +-1 sigma of a normal distribution (0.6827).
ONE_SIGMA = math.erf(1.0 / math.sqrt(2.0))
#: Flicker floor of the Allan deviation: sigma_min = sqrt(2 ln 2 / pi) * B = 0.664 B (IEEE 952).
FLICKER_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
_BI_DIVISOR = 0.664  # DESIGN §3: bias_instability = flat-region ADEV / 0.664

_TAU_KEYWORDS = ("octave", "decade", "all")


@dataclass(frozen=True)
class AllanParams:
    """Parameters of the Allan stage (one TOML section ``[allan]``).

    Attributes
    ----------
    tau_grid : str
        ``"octave"`` (m = 1, 2, 4, ...), ``"decade"`` (m = 1, 2, 4, 10, 20, 40, ...) or ``"all"``
        (every m; O(N^2), only for short records). tau = m / fs [s].
    confidence : float
        Two-sided confidence level of ``adev_lo``/``adev_hi`` and of every ``*_lo``/``*_hi``
        bound, in (0, 1); default 0.6827 (1 sigma).
    min_terms : int
        Smallest number of difference terms kept at a tau (allantools keeps n > 1, i.e. 2).
    noise_id_min_points : int
        Fewest cluster averages for the lag-1 autocorrelation noise identification (Riley
        recommends >= 30); below it the last identified type is carried, or a redder one when
        the slope of the curve over the span from the last identified tau demands it.
    slope_tolerance : float
        Tolerance on the local log-log slope when reading the -1/2 (white) and +1/2 (rate random
        walk) lines [dimensionless].
    bias_instability_rel_accuracy : float
        Relative half-width of the bias-instability confidence interval for which the required
        record length is reported (0.1 = +-10 %) [fraction].
    bias_instability_min_edf : float
        The flat-region minimum is taken among taus whose Allan variance has at least this many
        equivalent degrees of freedom (20: +-16 % at 1 sigma), so a lucky low point at the longest
        taus is not read as the floor [-].
    fit_gauss_markov : bool
        Add a first-order Gauss-Markov term (eq. 3) to the least-squares model fit.
    fit_model_error : float
        Relative error floor of each Allan variance point in the model fit [fraction]: real
        sensors deviate from the power-law model (filters, sample-and-hold, periodic terms) by a
        few percent, which the chi-squared error of the many-EDF short-tau points does not cover.
        0 is optimal when the model is exact (synthetic power-law noise).
    periodic_share_max : float
        A tau at which narrow spectral lines (a sinusoid, vibration: `periodic.periodic_lines`)
        explain more than this fraction of the Allan variance is left out of the slope readings
        of N and K and of the model fit, and the lines are named in the warnings [fraction];
        1 keeps every tau.
    min_samples : int
        Shortest record analysed [samples]; shorter ones raise DataError.
    static_window_s : float
        Window of the static-interval detector [s].
    static_acc_std_ms2 : float
        Standard deviation of the acceleration norm in a window that always counts as static
        [m/s^2] (the threshold is at least this).
    static_gyro_std_rad_s : float
        Same for each gyro axis [rad/s].
    static_noise_factor : float
        A noisy sensor at rest can exceed the fixed thresholds, so the threshold is raised to this
        factor times the recording's quietest windows (10th percentile of the window standard
        deviations), capped by ``static_acc_std_max_ms2`` / ``static_gyro_std_max_rad_s`` [-].
    static_acc_std_max_ms2 : float
        Cap of the acceleration threshold: walking is never static [m/s^2].
    static_gyro_std_max_rad_s : float
        Cap of the gyro threshold [rad/s].
    static_min_duration_s : float
        Shortest static stretch reported by `find_static_intervals` [s].
    static_max_gap_factor : float
        A time step longer than this many nominal sample periods breaks a static stretch.
    """

    tau_grid: str = "octave"
    confidence: float = ONE_SIGMA
    min_terms: int = 2
    noise_id_min_points: int = 30
    slope_tolerance: float = 0.15
    bias_instability_rel_accuracy: float = 0.1
    bias_instability_min_edf: float = 20.0
    fit_gauss_markov: bool = False
    fit_model_error: float = 0.02
    periodic_share_max: float = 0.1
    min_samples: int = 1000
    static_window_s: float = 1.0
    static_acc_std_ms2: float = 0.05
    static_gyro_std_rad_s: float = 0.01
    static_noise_factor: float = 3.0
    static_acc_std_max_ms2: float = 0.2
    static_gyro_std_max_rad_s: float = 0.05
    static_min_duration_s: float = 600.0
    static_max_gap_factor: float = 3.0

    def __post_init__(self) -> None:
        if self.tau_grid not in _TAU_KEYWORDS:
            raise ValueError(f"AllanParams.tau_grid must be one of {_TAU_KEYWORDS}, got {self.tau_grid!r}")
        _check_confidence(self.confidence)
        if int(self.min_terms) < 1:
            raise ValueError(f"AllanParams.min_terms must be >= 1, got {self.min_terms}")
        if int(self.noise_id_min_points) < 8:
            raise ValueError(f"AllanParams.noise_id_min_points must be >= 8, got {self.noise_id_min_points}")
        if not 0.0 < self.slope_tolerance < 0.5:
            raise ValueError(f"AllanParams.slope_tolerance must be in (0, 0.5), got {self.slope_tolerance}")
        if not 0.0 < self.bias_instability_rel_accuracy < 1.0:
            raise ValueError(
                "AllanParams.bias_instability_rel_accuracy must be in (0, 1), "
                f"got {self.bias_instability_rel_accuracy}"
            )
        if not self.bias_instability_min_edf >= 1.0:
            raise ValueError(f"AllanParams.bias_instability_min_edf must be >= 1, got {self.bias_instability_min_edf}")
        if not 0.0 <= self.fit_model_error < 1.0:
            raise ValueError(f"AllanParams.fit_model_error must be in [0, 1), got {self.fit_model_error}")
        if not 0.0 < self.periodic_share_max <= 1.0:
            raise ValueError(f"AllanParams.periodic_share_max must be in (0, 1], got {self.periodic_share_max}")
        if int(self.min_samples) < 16:
            raise ValueError(f"AllanParams.min_samples must be >= 16, got {self.min_samples}")
        for name in ("static_window_s", "static_acc_std_ms2", "static_gyro_std_rad_s", "static_min_duration_s",
                     "static_acc_std_max_ms2", "static_gyro_std_max_rad_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"AllanParams.{name} must be > 0, got {getattr(self, name)}")
        if not self.static_noise_factor >= 1.0:
            raise ValueError(f"AllanParams.static_noise_factor must be >= 1, got {self.static_noise_factor}")
        if self.static_acc_std_max_ms2 < self.static_acc_std_ms2 or \
                self.static_gyro_std_max_rad_s < self.static_gyro_std_rad_s:
            raise ValueError("AllanParams.static_*_std_max_* must be >= the matching static_*_std_* threshold")
        if not self.static_max_gap_factor >= 1.0:
            raise ValueError(f"AllanParams.static_max_gap_factor must be >= 1, got {self.static_max_gap_factor}")


def _check_confidence(confidence: float) -> None:
    if not (isinstance(confidence, (int, float)) and 0.0 < float(confidence) < 1.0):
        raise ValueError(f"confidence must be a probability in (0, 1), got {confidence!r}")
