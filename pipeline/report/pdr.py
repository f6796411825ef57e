"""Report page of pedestrian dead reckoning (chapter 3.3): OUT/pdr.md.

Reads ``trajectory`` (recording_id, step_index, t_s, heading_rad, x_m, y_m), ``closure`` (walks
with a known distance: closure_rel = |end − start| / distance walked and turn_deg for the walks
that return to their start, else NULL and a reason) and ``recordings``
(for recordings without a gyro, which get no track) of OUT/results.duckdb. Track plots in the
style of Figs. 6/8: x east, y north, equal axes, start and end marked.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.report.common import figures_dir, md_escape, md_table, query_frame, save_figure, table_exists  # noqa: E402
from pipeline.text import plural

TRACKS_PER_FIGURE = 12


def _with_origin(d: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """x, y (m) of a run of consecutive steps, led by the position before its first step (its end
    point minus its own displacement, as sql/080_closure.sql takes a walk's start point)."""
    x, y = d["x_m"].to_numpy(float), d["y_m"].to_numpy(float)
    first = d.iloc[0]
    if pd.notna(first.get("step_length_m")):
        x = np.r_[x[0] - first["step_length_m"] * np.cos(first["heading_rad"]), x]
        y = np.r_[y[0] - first["step_length_m"] * np.sin(first["heading_rad"]), y]
    return x, y


def _walk_steps(con) -> pd.DataFrame:
    """recording_id, first_step_index, last_step_index of the walks of known length (``closure``);
    empty when the table is missing or older than those columns (a database of an earlier version
    re-rendered by ``pdr-batch report``)."""
    cols = ["recording_id", "first_step_index", "last_step_index"]
    if not table_exists(con, "closure"):
        return pd.DataFrame(columns=cols)
    have = {r[0] for r in con.execute("describe closure").fetchall()}
    if not set(cols) <= have:
        return pd.DataFrame(columns=cols)
    return query_frame(con, "select recording_id, first_step_index, last_step_index from closure")


def _track_figures(tr: pd.DataFrame, walks: pd.DataFrame, figs: Path) -> list[str]:
    """Track plots, TRACKS_PER_FIGURE a figure. A recording with walks of known length (``walks``:
    recording_id, first_step_index, last_step_index, as in ``closure``) draws those walks in colour,
    start and end marked where the closure table measures them, and its other steps in grey (a trial's
    steps after its end, newuser6 M1); one without draws its whole track in colour."""
    ids = list(dict.fromkeys(tr["recording_id"]))
    links = []
    for page, start in enumerate(range(0, len(ids), TRACKS_PER_FIGURE)):
        chunk = ids[start:start + TRACKS_PER_FIGURE]
        ncol = min(4, len(chunk))
        nrow = int(np.ceil(len(chunk) / ncol))
        fig, axs = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 3.4 * nrow), squeeze=False)
        for ax, rid in zip(axs.ravel(), chunk, strict=False):
            d = tr[tr["recording_id"] == rid].sort_values("step_index")
            own = walks[walks["recording_id"] == rid]
            x, y = _with_origin(d)
            if own.empty:
                ax.plot(x, y, ".-", ms=3, lw=1, color="C0")
                ax.plot(x[0], y[0], "go", label="start")
                ax.plot(x[-1], y[-1], "rs", label="end")
            else:
                ax.plot(x, y, ".-", ms=2, lw=0.8, color="0.7", label="not in a walk of known length")
                for w in own.itertuples():
                    k = d["step_index"].between(w.first_step_index, w.last_step_index)
                    if not k.any():
                        continue
                    wx, wy = _with_origin(d[k])
                    ax.plot(wx, wy, ".-", ms=3, lw=1, color="C0")
                    ax.plot(wx[0], wy[0], "go", label="start")
                    ax.plot(wx[-1], wy[-1], "rs", label="end")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(str(rid)[:40], fontsize=9)
            ax.set_xlabel("x (m; east if ψ0 is from a compass)")
            ax.set_ylabel("y (m)")
            ax.grid(alpha=0.3)
        for ax in axs.ravel()[len(chunk):]:
            ax.axis("off")
        handles: dict[str, object] = {}
        for ax in axs.ravel()[:len(chunk)]:
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                handles.setdefault(lab, h)
        axs.ravel()[0].legend(list(handles.values()), list(handles), fontsize=7)
        links.append(save_figure(fig, figs, f"pdr_tracks_{page + 1}.png", f"PDR tracks {page + 1}", dpi=90))
    return links


def _turn_error_text(turn_deg: pd.Series) -> str:
    """The headline turn error of out-and-back walks: median of ||turn| − 180°| [°] over the walks
    whose |turn| [°] is within 90° of 180° (a U-turn; a loop's turn is no U-turn). The median |turn|
    itself sits near 180° even when every walk is off by 10° on either side."""
    a = turn_deg.dropna().abs()
    u = a[(a >= 90) & (a <= 270)]
    if u.empty:
        return ""
    which = "" if len(u) == len(a) else f" over the {plural(len(u), 'walk')} with a U-turn (|turn| within 90° of 180°)"
    return (f"; turn error median ||turn| − 180°| **{(u - 180).abs().median():.1f}°**{which} "
            f"(|turn| {u.min():.1f}–{u.max():.1f}°)")


def _closure_section(con) -> str:
    if not table_exists(con, "closure"):
        return "No closure table: `closure` is missing (walks that return to their start need segments or recordings with `walked_distance_m`).\n"
    cl = query_frame(con, "select * from closure order by recording_id, segment_id")
    if cl.empty:
        return "No walk with a known distance has a track, so no closure error is reported.\n"
    cl = cl.copy()
    cl["closure_pct"] = 100 * cl["closure_rel"]
    back = cl["returns_to_start"].fillna(False).astype(bool)
    lines = ["## Closure of walks that return to their start", "",
             "closure = |end − start| / distance walked; turn = median heading of the walk's last ⌊n/4⌋ steps "
             "(at least one; n = the walk's steps) minus that of its first ⌊n/4⌋ (eq. 18 step headings, +° = left). Only walks that the manifest says "
             "return to their start (`returns_to_start = yes` in segments.csv or recordings.csv: an out-and-back or "
             "a loop) have a closure error and a turn; for any other walk the end point is where the walk went, not "
             "an error, and both are left empty with the reason.", ""]
    ob = cl[back & cl["closure_rel"].notna()]
    if not ob.empty:
        lines += [f"Walks that return to their start: **{len(ob)}**; median closure error "
                  f"**{ob['closure_pct'].median():.2f} %** of the distance walked (75th percentile "
                  f"{ob['closure_pct'].quantile(0.75):.2f} %){_turn_error_text(ob['turn_deg'])}.", ""]
    else:
        lines += ["No walk of known length is declared to return to its start, so no closure error is reported.", ""]
    cols = [c for c in ("recording_id", "segment_id", "n_steps", "walked_distance_m", "pdr_distance_m", "closure_m",
                        "closure_pct", "turn_deg") if c in cl.columns]
    scored = back & cl["closure_rel"].notna()
    lines.append(md_table(cl.loc[scored, cols], digits=4) if scored.any() else "")
    rest = cl[~scored]
    if not rest.empty:
        lines += ["", f"Not scored ({plural(len(rest), 'walk')} of known length):", "",
                  md_table(rest[["recording_id", "segment_id", "n_steps", "walked_distance_m", "pdr_distance_m",
                                 "reason"]], digits=4)]
    return "\n".join(lines) + "\n"


def render(con, out_dir: Path) -> str:
    """Markdown of the PDR page; track figures into out_dir/figures."""
    figs = figures_dir(out_dir)
    parts = ["# Pedestrian dead reckoning (3.3)", "",
             "Heading from the gyro rate about the vertical (the gyro vector projected on the low-passed "
             "accelerometer's up direction, so a tilted unit works), gyro bias estimated on stationary intervals and "
             "interpolated between them, integrated by eq. 17, averaged over each step (eq. 18); positions by eq. 19 "
             "from x0, y0, ψ0 with step lengths Δs = K·p^q (eq. 13) averaged over the selected models of the "
             "recording's model group (`[step_length] model_average` best-ranked, `step_length_models.selected`). "
             "ψ from +x counter-clockwise; x is east and y north only when the manifest's `psi0_rad` comes from a "
             "compass (by default ψ0 = 0: the track starts along +x). A walk that also calibrated the step-length "
             "model has a track length in sample (its K was fitted on it); the out-of-sample distance error is the "
             "selection-honest one on the steps page.", ""]
    if not table_exists(con, "trajectory"):
        parts.append("No tracks: the table `trajectory` is missing.")
        return "\n".join(parts) + "\n"
    tr = query_frame(con, "select * from trajectory order by recording_id, step_index")
    no_gyro = query_frame(con, "select recording_id from recordings where status = 'ok' and not coalesce(has_gyro, false)") \
        if table_exists(con, "recordings") else pd.DataFrame()
    if tr.empty:
        parts.append("No tracks: no recording has both a gyro and detected steps with a step-length model.")
    else:
        n = tr["recording_id"].nunique()
        walks = _walk_steps(con)
        note = (" Where a recording holds walks of known length (segments or recordings with `walked_distance_m`), "
                "those walks are drawn in colour, their start and end marked where the closure table below "
                "measures them, and the recording's other steps in grey.") if len(walks) else ""
        parts += [f"Tracks of {plural(n, 'recording')}.{note}", "", *_track_figures(tr, walks, figs), ""]
    if not no_gyro.empty:
        names = ", ".join(md_escape(r) for r in no_gyro["recording_id"].head(30))
        more = f" and {len(no_gyro) - 30} more" if len(no_gyro) > 30 else ""
        parts += ["", f"No track for {plural(len(no_gyro), 'recording')} without a gyro (heading needs an angular rate "
                  f"sensor): {names}{more}.", ""]
    parts.append(_closure_section(con))
    return "\n".join(parts) + "\n"
