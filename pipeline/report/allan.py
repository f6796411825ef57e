"""Report page of the sensor characterisation (chapter Sect. 2.1.2, eq. 1; Sect. 2.2, Table 1): OUT/allan.md.

Reads the tables ``allan`` and ``noise_parameters`` (and ``recordings`` for the sample rate, when
present) of OUT/results.duckdb. Per recording and sensor: a log-log Allan deviation plot of the
three axes (overlapping estimator with chi-squared error bars, the chapter's non-overlapping eq. 1
as open points, slope guides -1/2, 0, +1/2 through the read noise terms, Fig. 2 style); the noise
terms in SI and datasheet units with their confidence intervals and warnings; the grade beside
Table 1 of the chapter; a Kalibr-style ``imu.yaml`` (written to OUT/kalibr/<recording>_imu.yaml
and shown in the page).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.grades import (
    BELOW_CONSUMER,
    DEG_H_TO_RAD_S,
    DEG_SQRT_H_TO_RAD_SQRT_S,
    GRADE_ORDER,
    GRADES,
    MG_TO_M_S2,
)
from pipeline.report.common import (
    draw_apart,
    figures_dir,
    fmt,
    md_escape,
    md_table,
    safe_name,
    table_frame,
    write_figure,
    write_file,
)

_AXIS_COLOURS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green"}
_SI_UNIT = {"gyro": "rad/s", "acc": "m/s²"}
_BI_DIVISOR = 0.664


def _frame(con, name: str) -> pd.DataFrame:
    return table_frame(con, name)


def _num(row, name: str) -> float:
    """A float column of a row, NaN when the column is absent or null."""
    v = row.get(name, float("nan")) if hasattr(row, "get") else getattr(row, name, float("nan"))
    try:
        v = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return v


def _flag(row, name: str) -> bool:
    v = row.get(name, False)
    try:
        return bool(v) and not (isinstance(v, float) and math.isnan(v))
    except (TypeError, ValueError):
        return False


def _col_flag(rows: pd.DataFrame, col: str, i: int) -> bool:
    """Row i of a boolean column, False when the column is absent or null."""
    if col not in rows.columns:
        return False
    return bool(pd.Series(rows[col]).fillna(False).astype(bool).iloc[i])


# ------------------------------------------------------------------ Kalibr
def kalibr_yaml(noise_rows: pd.DataFrame, fs_hz: float, rostopic: str = "/imu0") -> str:
    """Kalibr-style ``imu.yaml`` text from one recording's ``noise_parameters`` rows.

    Kalibr takes one value per sensor: the largest of the three axes is used (conservative).
    accelerometer_noise_density [m/s^2/sqrt(Hz)] and gyroscope_noise_density [rad/s/sqrt(Hz)] are
    the white-noise densities N; accelerometer_random_walk [m/s^3/sqrt(Hz)] and
    gyroscope_random_walk [rad/s^2/sqrt(Hz)] are the rate-random-walk coefficients K (a comment
    marks them when only an upper bound could be read, and a noise density that is an upper bound or
    extrapolated to tau = 1 s). A sensor without rows gets ``.nan``.

    Parameters
    ----------
    noise_rows : DataFrame
        Columns sensor, axis, white_noise, rate_random_walk (SI), optionally white_noise_bound,
        white_noise_extrapolated, rate_random_walk_bound.
    fs_hz : float
        Sample rate [Hz] (update_rate).
    rostopic : str
        IMU topic written into the file.

    Returns
    -------
    str
        YAML text.
    """
    if not (isinstance(fs_hz, (int, float, np.floating, np.integer)) and np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be a positive sample rate in Hz, got {fs_hz!r}")
    if not {"sensor", "white_noise", "rate_random_walk"} <= set(noise_rows.columns):
        raise ValueError("noise_rows needs the columns sensor, white_noise, rate_random_walk")
    lines = [
        "# Kalibr IMU noise model (continuous time), from the pdr-batch Allan deviation analysis.",
        "# Largest of the three axes. Kalibr's authors advise inflating these values for real use",
        "# (vibration, temperature); values read as upper bounds or extrapolated are marked.",
    ]

    def value(sensor: str, col: str) -> tuple[str, str]:
        rows = noise_rows[noise_rows["sensor"] == sensor]
        vals = pd.to_numeric(rows[col], errors="coerce").to_numpy(float) if len(rows) else np.array([])
        finite = np.isfinite(vals)
        if not finite.any():
            return ".nan", "  # not measured"
        i = int(np.flatnonzero(finite)[np.argmax(vals[finite])])
        note = ""
        if _col_flag(rows, col + "_bound", i):
            note = "  # upper bound: the slope it is read from is not in the record"
        elif _col_flag(rows, col + "_extrapolated", i):
            note = "  # extrapolated: the -1/2 slope is seen only away from tau = 1 s"
        return f"{float(vals[i]):.6e}", note

    for key, sensor, col, unit in (
        ("accelerometer_noise_density", "acc", "white_noise", "m/s^2/sqrt(Hz)"),
        ("accelerometer_random_walk", "acc", "rate_random_walk", "m/s^3/sqrt(Hz)"),
        ("gyroscope_noise_density", "gyro", "white_noise", "rad/s/sqrt(Hz)"),
        ("gyroscope_random_walk", "gyro", "rate_random_walk", "rad/s^2/sqrt(Hz)"),
    ):
        v, note = value(sensor, col)
        lines.append(f"{key}: {v}  # [{unit}]{note}")
    lines.append(f"rostopic: {rostopic}")
    lines.append(f"update_rate: {float(fs_hz):.6g}  # [Hz]")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ figure
#: (left, right, bottom, top) of the Allan figure, fractions of its 7.5 × 6.2 in: the legend sits
#: below the axes, where it covers no point or marker (N2 f: it hid the K markers at τ = 3 s).
ALLAN_FIGURE_MARGINS = (0.11, 0.98, 0.22, 0.94)


def _plot(allan: pd.DataFrame, noise: pd.DataFrame, title: str, path: Path, sensor: str) -> None:
    fig = _figure(allan, noise, title, sensor)
    # fixed margins: the tick labels are powers of ten and the axis labels one line each
    write_figure(fig, path, dpi=110, margins=ALLAN_FIGURE_MARGINS)


def _figure(allan: pd.DataFrame, noise: pd.DataFrame, title: str, sensor: str):
    """The Allan deviation figure of one sensor: curves with CI, the noise-term lines and their
    markers (▼ N, ◆ B, ▲ K), the model fit; the legend below the axes."""
    # imported here: the page is rendered in the run's process, its figures in the page workers
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 6.2))
    marks: list[float] = []  # marker heights, kept inside the y range
    unit = _SI_UNIT.get(sensor, "")
    tmin, tmax = float(allan["tau_s"].min()), float(allan["tau_s"].max())
    for axis in ("x", "y", "z"):
        c = _AXIS_COLOURS[axis]
        ov = allan[(allan["axis"] == axis) & (allan["method"] == "overlapping")].sort_values("tau_s")
        if len(ov):
            d = ov["adev"].to_numpy(float)
            yerr = np.vstack([d - ov["adev_lo"].to_numpy(float), ov["adev_hi"].to_numpy(float) - d])
            yerr = np.where(np.isfinite(yerr), np.clip(yerr, 0, None), 0.0)
            ax.errorbar(ov["tau_s"], d, yerr=yerr, color=c, marker="o", ms=3, lw=1.2, capsize=2,
                        label=f"{axis} overlapping (±CI)")
        if len(ov) and "fit_adev" in ov.columns and np.isfinite(pd.to_numeric(ov["fit_adev"], errors="coerce")).any():
            ax.plot(ov["tau_s"], pd.to_numeric(ov["fit_adev"], errors="coerce"), color=c, lw=2.5, alpha=0.25)
        no = allan[(allan["axis"] == axis) & (allan["method"] == "non_overlapping")]
        if len(no):
            ax.plot(no["tau_s"], no["adev"], ls="none", marker="s", ms=4, mfc="none", color=c,
                    label=f"{axis} non-overlapping (eq. 1)")
        nr = noise[noise["axis"] == axis]
        if len(nr):
            r = nr.iloc[0]
            tau = np.geomspace(tmin, tmax, 50)
            n_w, b, k = _num(r, "white_noise"), _num(r, "bias_instability"), _num(r, "rate_random_walk")
            if np.isfinite(n_w) and n_w > 0:
                ax.plot(tau, n_w / np.sqrt(tau), ls=":", color=c, lw=0.9)
                unsure = _flag(r, "white_noise_bound") or _flag(r, "white_noise_extrapolated")
                ax.plot([1.0], [n_w], marker="v", color=c, ms=7, ls="none", mfc="none" if unsure else c)
                marks.append(n_w)
            if np.isfinite(b) and b > 0:
                tb = _num(r, "tau_bias_instability_s")
                lo_t, hi_t = (tb / 10, tb * 10) if np.isfinite(tb) else (tmin, tmax)
                ax.plot([lo_t, hi_t], [_BI_DIVISOR * b] * 2, ls="--", color=c, lw=0.9)
                if np.isfinite(tb):
                    ax.plot([tb], [_BI_DIVISOR * b], marker="D", color=c, ms=6, ls="none",
                            mfc="none" if _flag(r, "bias_instability_bound") else c)
                    marks.append(_BI_DIVISOR * b)
            if np.isfinite(k) and k > 0:
                ax.plot(tau, k * np.sqrt(tau / 3.0), ls="-.", color=c, lw=0.9)
                ax.plot([3.0], [k], marker="^", color=c, ms=7, ls="none",
                        mfc="none" if _flag(r, "rate_random_walk_bound") else c)
                marks.append(k)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(tmin / 1.5, tmax * 1.5)
    ys = np.concatenate([allan["adev"].to_numpy(float), np.asarray(marks, dtype=float)])
    ys = ys[np.isfinite(ys) & (ys > 0)]
    if ys.size:
        ax.set_ylim(ys.min() / 2, ys.max() * 3)
    ax.set_xlabel("averaging time τ [s]")
    ax.set_ylabel(f"Allan deviation σ(τ) [{unit}]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    # slope guide legend entries
    ax.plot([], [], ls=":", color="grey", label="−½ slope: N/√τ (▼ N at τ = 1 s)")
    ax.plot([], [], ls="--", color="grey", label="0 slope: 0.664·B (◆ minimum)")
    ax.plot([], [], ls="-.", color="grey", label="+½ slope: K·√(τ/3) (▲ K at τ = 3 s)")
    ax.plot([], [], marker="D", mfc="none", color="grey", ls="none", label="hollow: a bound or an extrapolation")
    if "fit_adev" in allan.columns:
        ax.plot([], [], color="grey", lw=2.5, alpha=0.35, label="least-squares model fit")
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 0.005), ncol=3,
               frameon=False)
    return fig


# ------------------------------------------------------------------ tables
def _ci(row, name: str) -> str:
    lo, hi = _num(row, name + "_lo"), _num(row, name + "_hi")
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "–"
    return f"[{fmt(lo)}, {fmt(hi)}]"


def _datasheet(row: pd.Series, name: str) -> str:
    """The datasheet value of a noise term with its unit, – when the table has none."""
    if name + "_datasheet" not in row.index:
        return "–"
    return fmt(_num(row, name + "_datasheet")) + " " + str(row.get(name + "_unit", "") or "")


def _terms_table(noise: pd.DataFrame) -> str:
    rows = []
    for _, r in noise.iterrows():
        sensor = str(r["sensor"])
        unit = _SI_UNIT.get(sensor, "")
        bound_k = " (≤)" if _flag(r, "rate_random_walk_bound") else ""
        bound_n = " (≤)" if _flag(r, "white_noise_bound") else (" (extrap.)" if _flag(r, "white_noise_extrapolated")
                                                                  else "")
        bound_b = " (≤)" if _flag(r, "bias_instability_bound") else ""
        rows.append({
            "sensor": sensor, "axis": r["axis"],
            f"N [{unit}/√Hz]": fmt(_num(r, "white_noise")) + bound_n, "N CI": _ci(r, "white_noise"),
            "N datasheet": _datasheet(r, "white_noise"),
            f"B [{unit}]": fmt(_num(r, "bias_instability")) + bound_b, "B CI": _ci(r, "bias_instability"),
            "B datasheet": _datasheet(r, "bias_instability"), "τ_min [s]": fmt(_num(r, "tau_bias_instability_s")),
            f"K [{unit}/√s]": fmt(_num(r, "rate_random_walk")) + bound_k, "K CI": _ci(r, "rate_random_walk"),
            "K datasheet": _datasheet(r, "rate_random_walk"),
            "grade": str(r.get("grade", "")) + _basis_mark(r),
        })
    return md_table(pd.DataFrame(rows))


def _basis_mark(r) -> str:
    """" (at least)" / " (extrap.)" beside a grade that rests on a bound or an extrapolation."""
    basis = str(r.get("grade_basis", "") or "")
    marks = (["at least"] if "bound" in basis else []) + (["extrap."] if "extrapolation" in basis else [])
    return f" ({', '.join(marks)})" if marks else ""


def _fit_table(noise: pd.DataFrame) -> str:
    if "fit_white_noise" not in noise.columns:
        return ""
    rows = []
    for _, r in noise.iterrows():
        u = _SI_UNIT.get(str(r["sensor"]), "")
        rows.append({
            "sensor": r["sensor"], "axis": r["axis"], f"Q [{u}·s]": _num(r, "fit_quantization"),
            f"N [{u}/√Hz]": _num(r, "fit_white_noise"), f"B [{u}]": _num(r, "fit_bias_instability"),
            f"K [{u}/√s]": _num(r, "fit_rate_random_walk"), f"R [{u}/s]": _num(r, "fit_ramp"),
            "rms rel. residual": _num(r, "fit_rel_rms_residual"),
            "max rel. residual": _num(r, "fit_max_rel_residual"),
            "record [h]": _num(r, "record_length_s") / 3600.0,
            "record for ±10 % B [h]": _num(r, "required_record_length_s") / 3600.0,
        })
    return md_table(pd.DataFrame(rows))


def _worst(noise: pd.DataFrame, sensor: str, mark_floor: bool = True) -> str:
    """The worst axis's grade, "(at least)" (``mark_floor``) when it rests on a bound or an extrapolation."""
    rows = noise[noise["sensor"] == sensor]
    order = list(GRADE_ORDER) + [BELOW_CONSUMER]
    known = [(str(g), b) for g, b in zip(rows["grade"].astype(str),
                                         rows["grade_basis"] if "grade_basis" in rows else [None] * len(rows),
                                         strict=True) if str(g) in order]
    if not known:
        return "–"
    grade = max((g for g, _ in known), key=order.index)
    floor = any(k in str(b) for g, b in known if g == grade for k in ("bound", "extrapolation")) and grade != BELOW_CONSUMER
    return f"{grade} (at least)" if floor and mark_floor else grade


#: What a grade is and is not (newuser6 M3): the chapter's own words on Table 1.
GRADE_CAVEAT = ("The grade names the best column of Table 1 whose example values the measured terms meet. The "
                "chapter says of Table 1 that \"the values are examples only and should not be used as a "
                "definition of the different quality levels\": a grade here is a comparison with those examples, "
                "not a class of the sensor, and a term a few percent over an example value moves it a grade down "
                "(the worst axis's values are in the table, each axis's reason below).")


def _grade_table(noise: pd.DataFrame) -> str:
    g = noise[noise["sensor"] == "gyro"]
    a = noise[noise["sensor"] == "acc"]

    def worst_val(df: pd.DataFrame, col: str, scale: float) -> str:
        if df.empty or col not in df.columns:
            return "–"
        v = pd.to_numeric(df[col], errors="coerce").to_numpy(float)
        if not np.isfinite(v).any():
            return "–"
        i = int(np.nanargmax(v))
        flag = df[f"{col}_bound"].iloc[i] if f"{col}_bound" in df.columns else None
        bound = flag is not None and not pd.isna(flag) and bool(flag)
        return fmt(float(v[i]) / scale) + (" (≤)" if bound else "")

    acc = _worst(noise, "acc", mark_floor=False)
    rows = [
        {"parameter": "gyro bias instability [°/h]",
         **{k: fmt(GRADES[k].gyro_bias_instability_deg_h) for k in GRADE_ORDER},
         "this sensor (worst axis)": worst_val(g, "bias_instability", DEG_H_TO_RAD_S)},
        {"parameter": "gyro angular random walk [°/√h]",
         **{k: fmt(GRADES[k].gyro_arw_deg_sqrt_h) for k in GRADE_ORDER},
         "this sensor (worst axis)": worst_val(g, "white_noise", DEG_SQRT_H_TO_RAD_SQRT_S)},
        {"parameter": "acc pre-calibration bias [mg] (vs. measured bias instability)",
         **{k: fmt(GRADES[k].acc_bias_mg) for k in GRADE_ORDER},
         "this sensor (worst axis)": worst_val(a, "bias_instability", MG_TO_M_S2)},
        {"parameter": "grade", **{k: k for k in GRADE_ORDER},
         "this sensor (worst axis)": f"gyro: {_worst(noise, 'gyro')}; acc: "
                                     + (f"not excluded from {acc} (a necessary condition only)" if acc != "–" else "–")},
    ]
    return md_table(pd.DataFrame(rows))


def _fs_for(rid: str, recordings: pd.DataFrame, allan: pd.DataFrame) -> float:
    if not recordings.empty and "fs_hz" in recordings.columns:
        v = pd.to_numeric(recordings.loc[recordings["recording_id"] == rid, "fs_hz"], errors="coerce")
        v = v[np.isfinite(v)]
        if len(v):
            return float(v.iloc[0])
    t = pd.to_numeric(allan["tau_s"], errors="coerce")
    t = t[np.isfinite(t) & (t > 0)]
    return float(1.0 / t.min()) if len(t) else float("nan")


def render(con, out_dir: Path) -> str:
    """Markdown of the Allan page; figures into out_dir/figures, Kalibr files into out_dir/kalibr.

    Parameters
    ----------
    con : duckdb connection
        To OUT/results.duckdb (tables ``allan``, ``noise_parameters``, optionally ``recordings``).
    out_dir : pathlib.Path
        OUT.

    Returns
    -------
    str
        The page text (markdown).
    """
    out_dir = Path(out_dir)
    allan = _frame(con, "allan")
    noise = _frame(con, "noise_parameters")
    recordings = _frame(con, "recordings")
    parts = [
        "# Allan deviation and sensor noise terms",
        "",
        "Chapter Sect. 2.1.2 (eq. 1) and 2.2 (Table 1). Overlapping Allan deviation with confidence "
        "intervals from the equivalent degrees of freedom (Greenhall & Riley, noise type identified per τ; "
        "measured from the data at τ ≤ 33 samples) and the estimate's skewness (a shifted chi-squared, which "
        "keeps the nominal coverage where clusters are few), the chapter's non-overlapping estimator (eq. 1) "
        "beside it. Noise terms in SI: "
        "white noise N as a density (the −½ line at τ = 1 s), bias instability B = the flat region's first minimum / 0.664, "
        "rate random walk K (the +½ line at τ = 3 s); datasheet units: ARW °/√h and VRW m/s/√h, °/h and mg, "
        "°/h/√h and m/s/h/√h. (≤) marks a value that is only an upper bound because the curve does not show "
        "the slope or floor it is read from (a bias instability is a bound when white noise alone explains the "
        "minimum, or the curve still falls at the longest τ); (extrap.) marks a white noise read from a −½ slope "
        "that does not include τ = 1 s. A periodic disturbance (a narrow line in the record's spectrum: a "
        "sinusoid, vibration) is named in the warnings with its frequency; the τ where it holds more than "
        "`[allan] periodic_share_max` of the Allan variance are left out of the readings. A grade computed from a bound is marked (at least): the sensor is this "
        "grade or better. Gyros are graded by bias instability and ARW against Table 1; Table 1 "
        "gives no accelerometer noise terms, so accelerometers are graded by their bias instability against "
        "the table's pre-calibration bias (a necessary condition only).",
        "",
    ]
    if allan.empty or "recording_id" not in allan.columns:
        parts.append("No Allan analysis in this run (no recording with `purpose = static` and no long static "
                     "stretch found).")
        return "\n".join(parts) + "\n"
    figs = figures_dir(out_dir)
    kal_dir = out_dir / "kalibr"
    for rid in sorted(allan["recording_id"].astype(str).unique()):
        a_r = allan[allan["recording_id"].astype(str) == rid]
        n_r = noise[noise["recording_id"].astype(str) == rid] if not noise.empty and "recording_id" in noise.columns \
            else pd.DataFrame(columns=["sensor", "axis"])
        parts.append(f"## {md_escape(rid)}")
        parts.append("")
        for sensor in ("gyro", "acc"):
            a_s = a_r[a_r["sensor"] == sensor]
            if a_s.empty:
                continue
            name = f"allan_{safe_name(rid)}_{sensor}.png"
            draw_apart(_plot, a_s, n_r[n_r["sensor"] == sensor] if len(n_r) else n_r, f"{rid} — {sensor}",
                       figs / name, sensor)
            parts.append(f"![Allan deviation of {md_escape(rid)} {sensor}](figures/{name})")
            parts.append("")
        if n_r.empty:
            parts.append("No noise parameters for this recording.")
            parts.append("")
            continue
        parts.append("### Noise terms (slope-line reading, CI at the run's confidence level)")
        parts.append("")
        for sensor in ("gyro", "acc"):
            sub = n_r[n_r["sensor"] == sensor]
            if len(sub):
                parts.append(_terms_table(sub))
        if "fit_white_noise" in n_r.columns:
            parts.append("### Weighted least-squares fit of the full model (Q, N, B, K, R)")
            parts.append("")
            for sensor in ("gyro", "acc"):
                sub = n_r[n_r["sensor"] == sensor]
                if len(sub):
                    parts.append(_fit_table(sub))
        parts.append("### Grade beside Table 1")
        parts.append("")
        parts.append(GRADE_CAVEAT)
        parts.append("")
        parts.append(_grade_table(n_r))
        reasons = [f"- {md_escape(r['sensor'])} {md_escape(r['axis'])}: {md_escape(r['grade'])} — "
                   f"{md_escape(r.get('grade_reason', ''))}" for _, r in n_r.iterrows() if r.get("grade_reason")]
        if reasons:
            parts.extend(reasons)
            parts.append("")
        warns = [f"- {md_escape(r['sensor'])} {md_escape(r['axis'])}: {md_escape(r['warnings'])}"
                 for _, r in n_r.iterrows() if isinstance(r.get("warnings"), str) and r.get("warnings")]
        if warns:
            parts.append("**Warnings**")
            parts.append("")
            parts.extend(warns)
            parts.append("")
        fs = _fs_for(rid, recordings, a_r)
        if np.isfinite(fs) and fs > 0:
            text = kalibr_yaml(n_r, fs)
            kal_dir.mkdir(parents=True, exist_ok=True)
            fname = f"{safe_name(rid)}_imu.yaml"
            write_file(kal_dir / fname, text)
            parts.append(f"Kalibr `imu.yaml` ([kalibr/{fname}](kalibr/{fname})):")
            parts.append("")
            parts.append("```yaml")
            parts.append(text.rstrip("\n"))
            parts.append("```")
            parts.append("")
    return "\n".join(parts) + "\n"
