"""Allan deviation of inertial-sensor rate data, its confidence intervals, noise terms and grade.

Chapter Sect. 2.1.2 (eq. 1) and 2.2 (Table 1). Pure numpy/scipy, no I/O.

Data are *rate* samples y_k (gyro rad/s, accelerometer m/s^2) at a constant rate ``rate`` [Hz].
With the cluster averages ybar_tau(i) over tau = m / rate seconds:

* non-overlapping Allan variance (chapter eq. 1, NIST SP1065 eq. 6)::

      sigma^2(tau) = 1 / (2 (N_b - 1)) * sum_{i=1}^{N_b-1} (ybar(i+1) - ybar(i))^2

  with N_b = floor(N / m) disjoint clusters;
* overlapping Allan variance (NIST SP1065 eq. 7-8), every start sample::

      sigma^2(tau) = 1 / (2 m^2 (N + 1 - 2m)) * sum_i (S_{i+2m} - 2 S_{i+m} + S_i)^2

  with S the cumulative sum of the (mean-removed) samples, S_0 = 0.

Both are computed from one cumulative sum of the mean-removed data (float64; subtracting the mean
first keeps the round-off of S at the level of the noise, not of the bias). The overlapping sum is
evaluated in cache-sized chunks, so memory is the input plus one array of the same length.

Confidence intervals: chi-squared with the equivalent degrees of freedom (EDF) of Greenhall &
Riley ("Uncertainty of stability variances based on finite differences", PTTI 2003; also
Riley, "Handbook of frequency stability analysis", NIST SP1065 Sect. 5.3), for the power-law
noise type alpha (S_y(f) ~ f^alpha) identified at each tau by the lag-1 autocorrelation method
(Riley & Greenhall 2004) on the cluster averages and kept stable across taus; where fewer than
``noise_id_min_points`` clusters remain the last identified type is carried, or a redder one when
the slope over the span from the last identified tau demands it (`noise_id.noise_types`). For
white, flicker and random-walk rate noise Greenhall's filter factor F' is infinite (rate samples
as interval averages; see `edf.edf_greenhall_array`); at m <= 33 samples, where the published
algorithm's F' = m models the sampling, the EDF is measured from the correlations of the
estimate's own terms when the record has enough of them (`edf.edf_measured`). The intervals match
the estimate's first three cumulants (a shifted, scaled chi-squared; `edf.chi2_interval`), which
corrects the chi-squared interval's over-coverage where the EDF is small (73.1 % at 4 clusters).

IMU naming (IEEE Std 952/1431): alpha = 0 white rate noise (angle/velocity random walk, N),
alpha = -1 flicker (bias instability, B), alpha = -2 rate random walk (K), alpha = +2 / +1
quantisation-like noise (Q).

Modules: ``params`` (AllanParams), ``kernel`` (tau grid, cumulative-sum kernels), ``noise_id``
(lag-1 noise identification), ``edf`` (Greenhall EDF, chi-squared intervals), ``curve``
(AllanCurve, allan_curve, adev), ``fit`` (power-law model fit), ``terms`` (NoiseTerms,
noise_terms), ``grade`` (Table 1 grade, datasheet units), ``frames`` (characterise),
``static`` (find_static_intervals).
"""
from pipeline.signal.allan.curve import AllanCurve, adev, allan_curve, local_slopes
from pipeline.signal.allan.edf import (
    chi2_interval,
    edf_greenhall,
    edf_greenhall_array,
    edf_measured,
    required_record_length_s,
    skew_factor_array,
)
from pipeline.signal.allan.fit import fit_noise_model, model_adev
from pipeline.signal.allan.frames import ALLAN_COLUMNS, characterise
from pipeline.signal.allan.grade import (
    RAD_S_TO_DEG_H,
    RAD_SQRT_S_TO_DEG_SQRT_H,
    datasheet_units,
    grade_sensor,
)
from pipeline.signal.allan.kernel import centered_cumsum, tau_factors
from pipeline.signal.allan.noise_id import noise_id_lag1
from pipeline.signal.allan.params import FLICKER_FACTOR, ONE_SIGMA, AllanParams
from pipeline.signal.allan.static import find_static_intervals, moving_fraction
from pipeline.signal.allan.terms import NoiseTerms, noise_terms

__all__ = [
    "ALLAN_COLUMNS", "FLICKER_FACTOR", "ONE_SIGMA", "RAD_SQRT_S_TO_DEG_SQRT_H", "RAD_S_TO_DEG_H", "AllanCurve",
    "AllanParams", "NoiseTerms", "adev", "allan_curve", "centered_cumsum", "characterise", "chi2_interval",
    "datasheet_units", "edf_greenhall", "edf_greenhall_array", "edf_measured", "find_static_intervals", "moving_fraction", "fit_noise_model", "grade_sensor", "local_slopes",
    "model_adev", "noise_id_lag1", "noise_terms", "required_record_length_s", "skew_factor_array", "tau_factors",
]
