"""Centred moving windows, and the one stationary-sample detector built on them.

Pure numpy/scipy, no I/O. Every moving window here treats the ends of a signal the same way: the
signal is reflected about its first and last sample (``scipy.ndimage`` mode ``reflect``), so a
window near an end has the full length and the same weights as one in the middle.

:func:`stationary_mask` is the detector of still samples of the step detector's crossing level
(``[steps] level_mode = "stationary"``, acceleration norm only) and of the heading's gyro-bias
intervals (``[heading] stationary_*``, norm and gyro). It is not the static-stretch search of
the Allan stage (:func:`pipeline.signal.allan.find_static_intervals`): that one looks for stretches
of minutes to hours, on non-overlapping windows, with thresholds raised to the sensor's own noise
floor at rest, to give an Allan curve; this one marks the samples of second-long stops with fixed
thresholds.
"""
from __future__ import annotations

import numpy as np


def moving_mean(x: np.ndarray, n: int, axis: int = 0) -> np.ndarray:
    """Centred moving mean over ``n`` samples along ``axis``, edges by reflection.

    Parameters
    ----------
    x : ndarray, any unit u
    n : window length in samples (clipped to 1 … the length of ``x`` along ``axis``)

    Returns
    -------
    ndarray like ``x`` (float), unit u
    """
    from scipy import ndimage  # here: importing this module does not import scipy.ndimage

    x = np.asarray(x, float)
    n = max(1, min(int(n), x.shape[axis]))
    return ndimage.uniform_filter1d(x, size=n, axis=axis, mode="reflect")


def moving_std(x: np.ndarray, n: int, axis: int = 0) -> np.ndarray:
    """Centred moving (population) standard deviation over ``n`` samples along ``axis``, edges by
    reflection (:func:`moving_mean`); x in unit u, result in u."""
    x = np.asarray(x, float)
    m = moving_mean(x, n, axis)
    m2 = moving_mean(x * x, n, axis)
    return np.sqrt(np.maximum(m2 - m * m, 0.0))


def stationary_mask(acc_norm: np.ndarray, fs_hz: float, window_s: float, acc_std_max_ms2: float,
                    gyro: np.ndarray | None = None, gyro_std_max_rad_s: float = np.inf,
                    gyro_mean_max_rad_s: float = np.inf) -> np.ndarray:
    """Samples at which the sensor is still, by the statistics of a centred window around each.

    A sample is still when, over a window of ``window_s`` centred on it, the standard deviation of
    the acceleration norm is below ``acc_std_max_ms2`` and, with a gyro, the standard deviation of
    every gyro axis is below ``gyro_std_max_rad_s`` and the norm of the mean gyro vector below
    ``gyro_mean_max_rad_s`` (all strict).

    Parameters
    ----------
    acc_norm : (n,) acceleration norm, m/s²
    fs_hz : sampling rate, Hz
    window_s : window length, s (``round(window_s * fs_hz)`` samples, at least 2)
    acc_std_max_ms2 : threshold on the moving standard deviation of the norm, m/s²
    gyro : (n, 3) angular rate, rad/s, or None (the norm alone decides)
    gyro_std_max_rad_s, gyro_mean_max_rad_s : gyro thresholds, rad/s

    Returns
    -------
    (n,) bool
    """
    w = max(int(round(window_s * fs_hz)), 2)
    still = moving_std(acc_norm, w) < acc_std_max_ms2
    if gyro is not None:
        g = np.asarray(gyro, float)
        g_mean = moving_mean(g, w)
        g_std = np.sqrt(np.maximum(moving_mean(g * g, w) - g_mean**2, 0.0))
        still &= (g_std.max(axis=1) < gyro_std_max_rad_s) & (np.linalg.norm(g_mean, axis=1) < gyro_mean_max_rad_s)
    return still
