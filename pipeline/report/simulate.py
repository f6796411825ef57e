"""Report page of the sensor-grade error budgets (chapter 2.1.3, 2.2, 3.3): OUT/simulate.md.

Reads ``table2_accel_scale_effect``, ``table2_by_pattern`` (optional), ``table3_gyro_bias_effect``,
``table4_gyro_scale_effect``, ``pdr_error_budget`` and, when present, the per-recording
``noise_budget`` and ``error_model_fits`` of OUT/results.duckdb. Every cell of Tables 2-4 is put
beside the chapter's printed value with the relative difference. The Fig. 3 / 8 / 9 style figures
are re-simulated here (seeded, a fraction of a second) with :mod:`pipeline.simulate`.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.grades import DAY_S, HOUR_S, MIN_S, PRINTED_TABLE2, PRINTED_TABLE3, PRINTED_TABLE4  # noqa: E402
from pipeline.report.common import figures_dir, md_escape, md_table, table_exists, table_frame, write_figure  # noqa: E402


def _frame(con, name: str) -> pd.DataFrame:
    return table_frame(con, name)


def _rel(got: float, printed: float) -> str:
    if printed == 0 or got is None or not np.isfinite(got):
        return "–"
    return f"{100 * (got / printed - 1):+.1f} %"


def _human_time(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "–"
    if seconds >= 2 * DAY_S:
        return f"{seconds / DAY_S:.1f} days"
    if seconds >= 2 * HOUR_S:
        return f"{seconds / HOUR_S:.2f} h"
    return f"{seconds / MIN_S:.2f} min"


def _table2(con) -> str:
    df = _frame(con, "table2_accel_scale_effect")
    if df.empty:
        return "No Table 2 data: the table `table2_accel_scale_effect` is missing or empty (run `pdr-batch simulate`).\n"
    rows = []
    for r in df.itertuples():
        printed = next((v for q, v in PRINTED_TABLE2.items() if abs(q - r.q) < 1e-6), np.nan)
        rows.append((r.function, r.q, r.step_length_error_pct, printed, _rel(r.step_length_error_pct, printed)))
    out = pd.DataFrame(rows, columns=["function", "q", "simulated error (%)", "chapter (%)", "difference"])
    text = ["## Table 2 — accelerometer scale-factor error and the step-length function", "",
            "A simulated level belt unit walks 200 steps; a 1 % scale-factor error on all accelerometer axes; the "
            "pipeline's own preprocessing and step patterns (eq. 7–12) on the sensor with and without the error; K "
            "(eq. 14) fitted on the error-free sensor; error = Σ K·p'^q / Σ K·p^q − 1. Pattern: p5 (max − min of the "
            "norm, eq. 11).", "", md_table(out, digits=3)]
    bp = _frame(con, "table2_by_pattern")
    if not bp.empty:
        wide = bp.pivot_table(index="pattern", columns="function", values="step_length_error_pct")
        wide = wide[[c for c in ("raw", "square root", "cube root", "fourth root") if c in wide.columns]].reset_index()
        text += ["", "Every pattern (beyond the chapter): the step frequency p1 is immune, the variances p2/p3 scale "
                 "with the square of the scale factor, so their error is twice the chapter's figure.", "",
                 md_table(wide, digits=3)]
    return "\n".join(text) + "\n"


def _table3(con) -> str:
    df = _frame(con, "table3_gyro_bias_effect")
    if df.empty:
        return "No Table 3 data: the table `table3_gyro_bias_effect` is missing or empty.\n"
    rows = []
    labels = (("time_to_2pct_s", "time to 2 % relative position error", 0),
              ("time_to_3pct_s", "time to 3 % relative position error", 1),
              ("time_to_3deg_s", "time to 3° heading error", 2))
    for r in df.itertuples():
        pr = PRINTED_TABLE3.get(r.grade)
        for col, label, i in labels:
            got = float(getattr(r, col))
            printed = pr[i] if pr else np.nan
            rows.append((r.grade, r.bias_instability_deg_h, label, _human_time(got), got,
                         _human_time(printed), _rel(got, printed)))
    out = pd.DataFrame(rows, columns=["grade", "bias (°/h)", "quantity", "simulated", "simulated (s)", "chapter", "difference"])
    return "\n".join([
        "## Table 3 — uncompensated gyro bias", "",
        "0.75 m steps at 2 steps/s along +x; a constant gyro bias equal to the grade's bias instability (Table 1); "
        "eq. 17–19 streamed until the thresholds are crossed (gyro simulated at 10 Hz; exact for a constant bias "
        "on a straight walk). Relative position error = |estimated − true position| / distance travelled.", "",
        md_table(out, digits=4), "", "![Fig. 8 style](figures/sim_fig8_gyro_bias.png)", ""])


def _table4(con) -> str:
    df = _frame(con, "table4_gyro_scale_effect")
    if df.empty:
        return "No Table 4 data: the table `table4_gyro_scale_effect` is missing or empty.\n"
    rows = []
    for r in df.itertuples():
        ph, pp = PRINTED_TABLE4.get(r.grade, (np.nan, np.nan))
        rows.append((r.grade, r.scale_factor_error_pct, r.heading_error_deg, ph, _rel(r.heading_error_deg, ph),
                     r.relative_position_error_pct, pp, _rel(r.relative_position_error_pct, pp)))
    out = pd.DataFrame(rows, columns=["grade", "scale factor (%)", "heading error (°)", "chapter (°)", "difference",
                                      "rel. position error (%)", "chapter (%)", "difference "])
    return "\n".join([
        "## Table 4 — gyro scale-factor error after a 180° turn", "",
        "An in-place 180° turn from −180° (raised-cosine rate, 2 s, gyro at 100 Hz) with the grade's scale factor, "
        "then 60 s of 0.75 m steps at 2 steps/s along +x; values at the end of the walk (they are constant after "
        "the turn).", "", md_table(out, digits=4), "", "![Fig. 9 style](figures/sim_fig9_gyro_scale.png)", ""])


def _budget(con) -> str:
    df = _frame(con, "pdr_error_budget")
    text = ["## Monte Carlo PDR error budget per grade (beyond the chapter)", ""]
    if df.empty:
        text.append("No budget: the table `pdr_error_budget` is missing or empty.")
    else:
        paths = sorted(set(df["walk_path"].dropna())) if "walk_path" in df.columns else []
        walk = "; ".join(paths) or "(not recorded)"
        text += ["Each run: a random constant scale factor (1-σ = Table 1) and residual bias (1-σ = bias instability, "
                 "a gyro calibrated while stationary), Gauss–Markov bias instability (eq. 3, σ = bias instability, "
                 f"γ = 300 s), white angular random walk; the walk: {walk}; error against the error-free "
                 "mechanization, relative to the distance walked. Table 3 above walks a straight line; an open "
                 "path with turns grows its error more slowly, a closed one stays bounded. Seeded; `n_runs` and "
                 "`seed` in the table.",
                 "", md_table(df[[c for c in ("source", "duration_s", "distance_m", "n_runs", "seed",
                                              "median_position_error_m", "p95_position_error_m",
                                              "median_relative_error_pct", "p95_relative_error_pct",
                                              "median_heading_error_deg", "p95_heading_error_deg") if c in df.columns]],
                                  digits=3)]
    nb = _frame(con, "noise_budget")
    if not nb.empty and len(nb.columns) > 1:
        walks = sorted(set(nb["walk_path"].dropna())) if "walk_path" in nb.columns else []
        said = f"The walk: {'; '.join(walks)}." if walks else ""
        text += ["", "### Budgets implied by measured noise terms (Allan stage)", "", said, "",
                 md_table(_measured_grades(con, nb.drop(columns=["walk_path"], errors="ignore")), digits=3)]
    return "\n".join(text) + "\n"


def _measured_grades(con, nb: pd.DataFrame) -> pd.DataFrame:
    """``noise_budget`` rows with the grade column of a measured budget (NULL in the table: the
    terms are measured, not a grade's) showing the grade allan.md gives the gyro axis the budget
    used, marked "(Allan)" (newuser5 N16: "–" here, "below consumer" on allan.md)."""
    if "grade" not in nb.columns or not nb["grade"].isna().any() or "gyro_axis" not in nb.columns:
        return nb
    npar = _frame(con, "noise_parameters")
    if npar.empty or not {"recording_id", "sensor", "axis", "grade"} <= set(npar.columns):
        return nb
    gyro = npar[npar["sensor"] == "gyro"]
    graded = {(str(r.recording_id), str(r.axis)): str(r.grade) for r in gyro.itertuples() if pd.notna(r.grade)}
    out = nb.copy()
    out["grade"] = [g if pd.notna(g) else (f"{graded[(str(rid), str(ax))]} (Allan)" if (str(rid), str(ax)) in graded
                                           else g)
                    for g, rid, ax in zip(out["grade"], out["recording_id"], out["gyro_axis"], strict=True)]
    return out


def _fits(con) -> str:
    df = _frame(con, "error_model_fits")
    if df.empty:
        return ""
    cols = [c for c in ("recording_id", "sensor", "axis", "block_s", "model", "parameter", "value", "unit", "aic")
            if c in df.columns]
    lines = ["## Error-model fits of static recordings (eq. 2–5)", "",
             "Each axis's output averaged over blocks of `block_s` and fitted with each model; AIC compares the "
             "models of one series.", "", md_table(df[cols], digits=4), ""]
    if "note" in df.columns:
        noted = df[df["note"].notna()].drop_duplicates(["recording_id", "sensor", "axis"])
        lines += [f"- **{md_escape(r.recording_id)} {md_escape(r.sensor)} {md_escape(r.axis)}**: {md_escape(r.note)}"
                  for r in noted.itertuples()]
        if len(noted):
            lines.append("")
    return "\n".join(lines)


def _fig3(df: pd.DataFrame, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(df["sample"], df["white_noise"], lw=0.6, label="white noise (driving noise η)")
    ax.plot(df["sample"], df["random_walk"], lw=1.2, label="random walk (eq. 4)")
    ax.plot(df["sample"], df["gauss_markov"], lw=1.2, label="Gauss–Markov, γ = 300 samples (eq. 3)")
    ax.set_xlabel("sample")
    ax.set_ylabel("value (units of σ_η)")
    ax.set_title("Fig. 3 style: realisations from the same driving noise")
    ax.legend(loc="upper left")
    ax.grid(alpha=0.3)
    write_figure(fig, path, dpi=110)


def _fig_track(s: pd.DataFrame, path: Path, title: str, heading: pd.DataFrame | None = None) -> None:
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    h = s if heading is None else heading
    axs[0].plot(h["t_s"] / 60, h["heading_error_deg"])
    axs[0].set_xlabel("time (min)")
    axs[0].set_ylabel("heading error (°)")
    axs[0].set_title("(a) heading error")
    axs[1].plot(s["x_true_m"], s["y_true_m"], label="true")
    axs[1].plot(s["x_est_m"], s["y_est_m"], "--", label="estimated")
    axs[1].set_xlabel("x, east (m)")
    axs[1].set_ylabel("y, north (m)")
    axs[1].set_title("(b) coordinates")
    axs[1].legend()
    axs[2].plot(s["t_s"] / 60, s["relative_position_error_pct"])
    axs[2].set_xlabel("time (min)")
    axs[2].set_ylabel("relative position error (%)")
    axs[2].set_title("(c) position error / distance")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.ticklabel_format(useOffset=False, axis="y")
    axs[2].set_ylim(0, 1.15 * float(s["relative_position_error_pct"].max()) + 1e-9)
    fig.suptitle(title)
    write_figure(fig, path, dpi=110)


def render(con, out_dir: Path) -> str:
    """Markdown of the sensor-grade section; figures into out_dir/figures."""
    figs = figures_dir(out_dir)
    series = {name: table_frame(con, name).sort_values(key, ignore_index=True) if table_exists(con, name)
              else pd.DataFrame() for name, key in (("fig3_series", "sample"), ("fig8_series", "t_s"),
                                                    ("fig9_series", "t_s"), ("fig9_heading", "t_s"))}
    fig3 = "No Fig. 3 data: the table `fig3_series` is missing (run `pdr-batch simulate`)."
    if not series["fig3_series"].empty:
        _fig3(series["fig3_series"], figs / "sim_fig3_error_models.png")
        fig3 = "![Fig. 3 style](figures/sim_fig3_error_models.png)"
    if not series["fig8_series"].empty:
        _fig_track(series["fig8_series"], figs / "sim_fig8_gyro_bias.png",
                   "Fig. 8 style: consumer gyro bias 25 °/h, walking along +x")
    if not series["fig9_series"].empty:
        _fig_track(series["fig9_series"], figs / "sim_fig9_gyro_scale.png",
                   "Fig. 9 style: 1 % gyro scale-factor error, 180° turn from −180°, then along +x",
                   heading=series["fig9_heading"])
    parts = [
        "# Sensor grade and PDR error budget", "",
        "Tables 2–4 of the chapter reproduced by running the pipeline's own code (step patterns, eq. 17–19) on "
        "simulated sensor data with the Table 1 presets; every cell beside the chapter's printed value.", "",
        "## Error models (2.1.3)", "", fig3, "",
        _table2(con), _table3(con), _table4(con), _budget(con), _fits(con),
    ]
    return "\n".join(p for p in parts if p is not None)

