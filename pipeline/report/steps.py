"""Report page OUT/steps.md: step detection (Fig. 4 style), step-count errors, step-length models
(Fig. 5 style), K per calibration group, step-event precision/recall."""
from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.report.common import (  # noqa: E402
    MODE_COLORS,
    figures_dir,
    fmt,
    md_escape,
    md_table,
    outside_classes_lines,
    safe_name,
    save_figure,
    table_exists,
)
from pipeline.text import plural

N_SAMPLE_RECORDINGS = 3


def _df(con, sql: str) -> pd.DataFrame:
    return con.execute(sql).fetchdf()


def _has_rows(con, name: str) -> bool:
    """Whether table/view `name` exists and has rows (results fully fetched: duckdb forbids new work
    on a connection with an unfinished result)."""
    q = "select count(*) from information_schema.tables where table_name = ?"
    if con.execute(q, [name]).fetchall()[0][0] == 0:
        return False
    return con.execute(f'select count(*) from "{name}"').fetchall()[0][0] > 0


def _norm(con, recording_id: str, figure: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, norm_ms2) of one figure's norm series (table `norm_series`, written by the kernels)."""
    if not _has_rows(con, "norm_series"):
        return np.zeros(0), np.zeros(0)
    df = con.execute("select t_s, norm_ms2 from norm_series where recording_id = ? and figure = ? order by t_s",
                     [recording_id, figure]).fetchdf()
    return df["t_s"].to_numpy(float), df["norm_ms2"].to_numpy(float)


def _scope_text(r) -> str:
    """Which part of a recording a `step_cadence` row covers: the whole recording or one segment, with
    its span [s] on the recording's clock."""
    span = f"{float(r.start_s):.1f}–{float(r.end_s):.1f} s"
    return f"the whole recording, {span}" if r.scope == "recording" else f"segment {md_escape(str(r.segment_id))}, {span}"


def _figure_recordings(con) -> list[tuple[str, str]]:
    """(recording_id, why shown) of the step-detection figures: the recordings whose count is
    doubtful (cadence check) or furthest from the truth first, then a spread of the others."""
    ids = _df(con, "select recording_id from steps group by recording_id order by recording_id")["recording_id"].tolist()
    picked: dict[str, str] = {}
    if _has_rows(con, "step_cadence"):
        # the most doubtful row of each recording, with its scope: a recording's count can be doubtful
        # while a segment inside it is exact (the walk-off after a trial counts at recording scope)
        for r in _df(con, "select recording_id, scope, segment_id, start_s, end_s, detected_steps, cadence_steps "
                          "from step_cadence where flagged order by abs(cadence_disagreement) desc nulls last, "
                          "recording_id, scope, segment_id").itertuples(index=False):
            implied = (f", about {float(r.cadence_steps):.0f} from the cadence"
                       if pd.notna(r.cadence_steps) else "")
            picked.setdefault(r.recording_id, f"doubtful count of {_scope_text(r)} (cadence check: "
                                              f"{int(r.detected_steps)} detected{implied})")
    if _has_rows(con, "step_count_errors"):
        for r in _df(con, "select recording_id, segment_id, rel_error from step_count_errors where abs(rel_error) > 0.05 "
                          "order by abs(rel_error) desc, recording_id").itertuples(index=False):
            picked.setdefault(r.recording_id, f"step-count error {100 * float(r.rel_error):+.1f} % in segment "
                                              f"{md_escape(str(r.segment_id))}")
    chosen = [(rid, why) for rid, why in picked.items() if rid in ids][:N_SAMPLE_RECORDINGS - 1]
    rest = [rid for rid in ids if rid not in dict(chosen)]
    n_rest = min(N_SAMPLE_RECORDINGS - len(chosen), len(rest))
    if n_rest:
        chosen += [(rest[i], "sample") for i in np.linspace(0, len(rest) - 1, n_rest).astype(int)]
    return chosen


def _fig4(con, figs: Path) -> list[str]:
    """Norm with detected and inferred step starts (and reference events): the doubtful or worst
    counted recordings first (`_figure_recordings`), then a sample of the others."""
    lines = []
    chosen = _figure_recordings(con)
    if not chosen:
        return ["No steps were detected, so there is no step-detection figure.\n"]
    have_events = _has_rows(con, "events")
    has_inferred = "inferred" in {r[0] for r in con.execute("describe steps").fetchall()}
    for rid, why in chosen:
        t, norm = _norm(con, rid, "step_detection")
        if t.size == 0:
            lines.append(f"Could not plot {md_escape(rid)}: its norm series is missing.\n")
            continue
        t0, t1 = float(t[0]), float(t[-1])
        inf_col = "inferred" if has_inferred else "false"
        sdf = con.execute(f"select t_start_s, {inf_col} as inferred from steps where recording_id = ? and "
                          "t_start_s between ? and ? order by t_start_s", [rid, t0, t1]).fetchdf()
        st = sdf["t_start_s"].to_numpy(float)
        inferred = sdf["inferred"].fillna(False).to_numpy(bool)
        fig, ax = plt.subplots(figsize=(9, 3.2))
        ax.plot(t - t0, norm, lw=1.0, label="acceleration norm (eq. 6)")
        ax.plot(st[~inferred] - t0, np.interp(st[~inferred], t, norm), "rv", label="detected step start")
        if inferred.any():
            ax.plot(st[inferred] - t0, np.interp(st[inferred], t, norm), "v", mfc="none", mec="tab:orange",
                    label="inferred step (the norm shows none)")
        if have_events:
            ev = con.execute("select t_s from events where recording_id = ? and t_s between ? and ? and "
                             "coalesce(kind, 'step') = 'step'", [rid, t0, t1]).fetchdf()["t_s"].to_numpy()
            if ev.size:
                ax.plot(ev - t0, np.full(ev.size, float(np.min(norm))), "k^", label="reference step event")
        ax.set_xlabel("time from the start of this excerpt [s]")
        ax.set_ylabel("norm [m/s²]")
        ax.set_title(textwrap.fill(f"Step detection: {rid} ({why}; excerpt from t = {t0:.2f} s on its clock)",
                                   110), fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
        lines.append(save_figure(fig, figs, f"steps_{safe_name(rid)}.png",
                                 f"step detection, {md_escape(rid)} ({why})") + "\n")
    return lines


def _fig5(con, figs: Path) -> list[str]:
    m = _df(con, "select * from step_length_models order by calibration_group, rank")
    out = []
    groups = sorted(set(m["calibration_group"])) if "calibration_group" in m.columns else []
    if len(groups) == 2 and "(pooled)" in groups and "n_walks" in m.columns:
        # one group: '(pooled)' holds the same walks, so the same models and errors (newuser5 N16:
        # its figure was drawn twice)
        other = next(g for g in groups if g != "(pooled)")
        n = {g: set(m.loc[m["calibration_group"] == g, "n_walks"]) for g in groups}
        if n["(pooled)"] == n[other]:
            m = m[m["calibration_group"] != "(pooled)"]
            out.append(f"Group `(pooled)` holds the same walks as group {md_escape(other)}: the same models, drawn "
                       "once.\n")
    for grp, g in m.groupby("calibration_group", sort=True):
        g = g.sort_values("rank").head(15)
        labels = [f"{r.pattern}, q={fmt(float(r.q), 2)}" for r in g.itertuples()]
        x = np.arange(len(g))
        fig, ax = plt.subplots(figsize=(9, 3.5))
        ax.bar(x - 0.2, 100 * g["rel_error_in_sample"].to_numpy(float), 0.4, label="in-sample (chapter, eq. 16)")
        ax.bar(x + 0.2, 100 * g["rel_error_loo"].to_numpy(float), 0.4, label="leave-one-walk-out")
        ax.set_xticks(x)
        ax.set_xticklabels(labels, rotation=60, ha="right", fontsize=8)
        ax.set_ylabel("relative distance error [%]")
        ax.set_title(f"15 best step-length models, group {grp}")
        ax.legend(fontsize=8)
        out.append(save_figure(fig, figs, f"step_models_{safe_name(grp)}.png",
                               f"15 best models, group {md_escape(grp)}") + "\n")
    return out


def _walking_section(con, figs: Path) -> list[str]:
    """Steps kept for PDR in recordings without labels (4.4): table and norm-with-modes figures."""
    head = ["## Walking in recordings without labels (4.4)\n"]
    outside = outside_classes_lines(con, isolated=False)
    warn = ["**Warning:** motion outside the trained classes:\n", "\n".join(outside) + "\n"] if outside else []
    if not (_has_rows(con, "pdr_steps") or _has_rows(con, "motion_intervals")):
        return head + (warn or ["Every recording with steps has labels (activity or segments), so all its steps "
                                "are used.\n"])
    summary = _df(con, """
        with unl as (
            select distinct recording_id from motion_intervals
            union select distinct recording_id from pdr_steps where mode_source <> 'labels'
        ),
        det as (select recording_id, count(*) as detected_steps from steps group by recording_id),
        used as (select recording_id, any_value(mode_source) as mode_source, count(*) as pdr_steps
                 from pdr_steps group by recording_id),
        modes as (select recording_id, label, sum(end_s - start_s) as s from motion_intervals group by all)
        select u.recording_id, coalesce(used.mode_source, 'classifier') as mode_source,
               coalesce(det.detected_steps, 0) as detected_steps, coalesce(used.pdr_steps, 0) as pdr_steps,
               (select sum(s) from modes m where m.recording_id = u.recording_id and m.label = 'walking') as walking_s,
               (select string_agg(label || ' ' || round(s, 1) || ' s', ', ' order by label) from modes m
                 where m.recording_id = u.recording_id) as modes
        from unl u left join det using (recording_id) left join used using (recording_id)
        order by u.recording_id""")
    if summary.empty:
        return head + (warn or ["Every recording with steps has labels (activity or segments), so all its steps "
                                "are used.\n"])
    lines = head + [
        "A recording without labels is classified window by window (classify.md); only its steps whose "
        "midpoint lies in an interval of a PDR mode (`[classify] pdr_modes`, default walking) feed the "
        "step counts, step-length models, distances and tracks (table `pdr_steps`), with the steps that "
        "continue such an interval's rhythm past its edge into a still mode up to a stop (table `walk_edges`). "
        "`unclassified` "
        "means the folder's labels name fewer than two motion modes, so no classifier could be trained and "
        "every step is kept.\n",
        md_table(summary), *warn]
    for rid in summary["recording_id"].iloc[:N_SAMPLE_RECORDINGS]:
        tn, norm = _norm(con, rid, "motion_modes")
        if tn.size == 0:
            lines.append(f"Could not plot {md_escape(rid)}: its norm series is missing.\n")
            continue
        iv = con.execute("select label, start_s, end_s from motion_intervals where recording_id = ?", [rid]).fetchdf()
        st = con.execute("select t_start_s from steps where recording_id = ? order by t_start_s", [rid]).fetchdf()
        kept = set(con.execute("select t_start_s from pdr_steps where recording_id = ?", [rid]).fetchdf()["t_start_s"])
        fig, ax = plt.subplots(figsize=(10, 3.2))
        t0 = float(tn[0])  # time from the recording's start: an epoch clock read +1.797322e9 on the axis
        for lab, a, b in iv.itertuples(index=False):
            ax.axvspan(a - t0, b - t0, color=MODE_COLORS.get(lab, "tab:gray"), alpha=0.15, lw=0)
        ax.plot(tn - t0, norm, lw=0.6, color="k", label="acceleration norm (eq. 6)")
        t = st["t_start_s"].to_numpy(float)
        used = np.array([x in kept for x in t], dtype=bool)
        y = np.interp(t, tn, norm)
        ax.plot(t[used] - t0, y[used], "v", color="tab:green", ms=4, label="step used for PDR")
        ax.plot(t[~used] - t0, y[~used], "x", color="tab:red", ms=4, label="step left out (not walking)")
        handles, labels = ax.get_legend_handles_labels()
        for lab in sorted(set(iv["label"])):
            handles.append(plt.Rectangle((0, 0), 1, 1, color=MODE_COLORS.get(lab, "tab:gray"), alpha=0.3))
            labels.append(f"classified {lab}")
        ax.legend(handles, labels, loc="upper right", fontsize=7, ncol=2)
        ax.set_xlabel(f"time from the recording's start [s] (t = {t0:.2f} s on its clock)")
        ax.set_ylabel("norm [m/s²]")
        ax.set_title(f"Motion modes and steps used for PDR: {rid}")
        lines.append(save_figure(fig, figs, f"walking_{safe_name(rid)}.png",
                                 f"walking intervals, {md_escape(rid)}") + "\n")
    return lines


def _against_label_section(con) -> list[str]:
    """Steps kept for PDR in stretches whose label is not a PDR mode (e.g. 20 steps in a recording
    labelled stationary): the label or the detector is wrong, and the steps still move the track."""
    if not _has_rows(con, "pdr_steps"):
        return []
    if "stretch_is_pdr_mode" not in {r[0] for r in con.execute("describe pdr_steps").fetchall()}:
        return []
    df = _df(con, """
        select recording_id, stretch_label as label, count(*) as steps,
               round(min(t_start_s), 2) as first_s, round(max(t_end_s), 2) as last_s
        from pdr_steps
        where mode_source = 'labels' and stretch_label is not null and not stretch_is_pdr_mode
        group by all
        order by steps desc, recording_id""")
    if df.empty:
        return []
    n = int(df["steps"].sum())
    lines = ["## Steps against their label\n",
             f"{plural(n, 'step')} in {plural(df['recording_id'].nunique(), 'recording')} lie in stretches labelled "
             "with a mode that is not one of `[classify] pdr_modes` (default walking), and still feed the "
             "counts, step-length models and tracks (a labelled recording keeps all its steps, `pdr_steps.mode_source"
             " = 'labels'`). In a stretch labelled running they are real steps, but the step-length models are "
             "walking models; in one labelled stationary, one or two at the edge of a walk are its first or last "
             "step, more mean that the label or the detection is wrong there (`pdr_steps.stretch_label`).\n",
             md_table(df.head(20))]
    if len(df) > 20:
        lines.append(f"… and {len(df) - 20} more (`select * from pdr_steps where not stretch_is_pdr_mode`).\n")
    return lines


def render(con, out_dir: Path) -> str:
    """Render OUT/steps.md from results.duckdb; returns the markdown text.

    Parameters
    ----------
    con : duckdb connection to OUT/results.duckdb
    out_dir : OUT (figures go to OUT/figures)
    """
    out_dir = Path(out_dir)
    figs = figures_dir(out_dir)
    md = ["# Steps and step length\n",
          "Step starts are g-crossings of the acceleration norm followed by a rise rate and a peak "
          "height above limits (chapter 3.1); step patterns p1…p6 (eq. 7–12); step-length models "
          "Δs = K·p^q (eq. 13) with K fitted by eq. 14 and errors by eq. 16.\n"]

    md.append("## Step detection\n")
    if _has_rows(con, "steps"):
        cols = {r[0] for r in con.execute("describe steps").fetchall()}
        inf = "sum(case when inferred then 1 else 0 end)" if "inferred" in cols else "0"
        n = _df(con, f"select count(*) as n_steps, count(distinct recording_id) as n_recordings, {inf} as n_inf "
                     "from steps")
        extra = (f" ({int(n.n_inf[0])} of them inferred where the norm cannot show a step: dropped-packet gaps, "
                 "turns on the spot, irregular stretches inside a walk; `steps.inferred`)") if int(n.n_inf[0] or 0) else ""
        md.append(f"{plural(int(n.n_steps[0]), 'step')} detected in {plural(int(n.n_recordings[0]), 'recording')}{extra}.\n")
        md += _fig4(con, figs)
    else:
        static = _df(con, "select count(*) as n from recordings where status = 'ok' and purpose = 'static'") \
            if table_exists(con, "recordings") else None
        n_static = int(static.n[0]) if static is not None and len(static) else 0
        md.append(f"No steps: {plural(n_static, 'static recording')} (`purpose = static`) and no walk.\n"
                  if n_static and not _has_rows(con, "pdr_steps")
                  else "No data: the `steps` table is missing or empty.\n")

    if _has_rows(con, "steps"):
        md += _walking_section(con, figs)

    md.append("## Step-count errors\n")
    if _has_rows(con, "step_count_errors"):
        cols = {r[0] for r in con.execute("describe step_count_errors").fetchall()}
        extra = (", cadence_steps, cadence_disagreement, case when cadence_flagged then 'DOUBTFUL' else '' end "
                 "as cadence_check" if "cadence_flagged" in cols else "")
        e = _df(con, f"select recording_id, segment_id, true_steps, detected_steps, rel_error{extra} "
                     "from step_count_errors order by recording_id, segment_id")
        mape = float(np.nanmean(np.abs(e["rel_error"].to_numpy(float))))
        md.append(f"Mean absolute percentage error over {plural(len(e), 'segment')}: {100 * mape:.2f} %.\n")
        if extra:
            md.append("`cadence_steps` is the count implied by an independent cadence estimate (autocorrelation "
                      "of the norm, `step_cadence`); DOUBTFUL rows disagree with it by more than "
                      "`[cadence] max_disagreement` or hold periodic motion with no step.\n")
        md.append(md_table(e))
    else:
        md.append("No data: no segment has a known step count.\n")

    if _has_rows(con, "step_cadence"):
        f = _df(con, "select recording_id, scope, segment_id, detected_steps, cadence_steps, cadence_sps, reason "
                     "from step_cadence where flagged order by recording_id, scope, segment_id")
        md.append("## Doubtful step counts\n")
        if len(f):
            md.append(f"{len(f)} {'recording or segment' if len(f) == 1 else 'recordings or segments'} where the detected count disagrees with the independent "
                      "cadence estimate, or where periodic motion lasts with no detected step (also in "
                      "`recordings.warnings`):\n")
            md.append(md_table(f))
        else:
            md.append("Every detected count agrees with the independent cadence estimate.\n")
        md.append("The check sees disagreements larger than `[cadence] max_disagreement` of the count and than "
                  "what the estimate resolves there (a few steps of a short walk): a count off by a step or two in "
                  "a 30-step walk (steps read in a U-turn, a last step missed) passes it unflagged.\n")

    md += _against_label_section(con)

    if _has_rows(con, "step_event_scores"):
        md.append("## Step events against the reference\n")
        s = _df(con, "select recording_id, coalesce(scope, 'recording') as scope, segment_id, n_reference, "
                     "n_detected, precision, recall, timing_error_s, offset_s, tolerance_s from step_event_scores "
                     "order by recording_id, scope, segment_id")
        tol = fmt(float(s.tolerance_s.iloc[0])) if len(s) else "?"
        md.append(f"A detected step start matches a reference event within ±{tol} s after removing the "
                  "recording's constant offset (the detector's start precedes a foot-contact event by a "
                  "fraction of a step); inferred steps (gaps, turns) count as detections. A segment's "
                  f"`n_detected` counts the starts within the segment widened by ±{tol} s, so it can exceed the "
                  "count table's `detected_steps` (steps whose middle lies inside the segment) by a step.\n")
        for scope, what in (("recording", "whole recordings"), ("segment", "labelled walking segments")):
            g = s[s.scope == scope]
            if len(g):
                md.append(f"- {what} ({len(g)}): mean precision {fmt(float(g.precision.mean()))}, mean recall "
                          f"{fmt(float(g.recall.mean()))}, mean timing error {fmt(float(g.timing_error_s.mean()))} s")
        md.append("")
        md.append(md_table(s.drop(columns=["tolerance_s"])))

    md.append("## Step-length models\n")
    if _has_rows(con, "step_length_models"):
        md += _fig5(con, figs)
        if _has_rows(con, "step_length_groups"):
            groups = _df(con, "select * from step_length_groups order by calibration_group")
            for w in groups["warning"].dropna():
                md.append(f"**Warning:** {md_escape(str(w))}.\n")
            md.append("Distance error per calibration group (fractions). **rel_error_selection_honest** is the "
                      "error to expect on a new walk: each walk is predicted by models chosen and fitted without "
                      "it (nested leave-one-walk-out). rel_error_loo_best is the leave-one-walk-out error of the "
                      "group's best model, whose choice saw every walk: optimistic. model_group `(pooled)`: the "
                      "group has fewer than `[step_length] min_group_walks` calibration walks and uses the model "
                      "pooled over all groups; few_walks: fewer than 3 walks, its errors cannot be measured.\n")
            md.append(md_table(groups.drop(columns=["warning"])))
        best = _df(con, "select calibration_group, pattern, q, K, rel_error_in_sample, rel_error_loo "
                        "from step_length_models where rank = 1 order by calibration_group")
        md.append("Best single model (lowest leave-one-walk-out error) and its K per calibration group "
                  "(K in m per unit of p^q; in-sample choice):\n")
        md.append(md_table(best))
        if _has_rows(con, "distance_estimates"):
            cols = {r[0] for r in con.execute("describe distance_estimates").fetchall()}
            why = ", reason" if "reason" in cols else ""
            left = _df(con, "select recording_id, segment_id, missing_fraction, true_m, estimated_m_loo, "
                            f"estimated_m_loo / true_m - 1 as rel_error{why} from distance_estimates "
                            "where rank = 1 and not calibration order by recording_id, segment_id")
            if len(left):
                md.append(f"{len(left)} walks did not calibrate: they lost more than `[steps] "
                          "max_missing_calibration` of their raw samples to dropped packets (their step patterns "
                          "are biased), or no step was detected in them (no estimate); they did not fit K or "
                          "rank the models (`n_walks_excluded`). Their out-of-sample estimates with the best "
                          "model of their group:\n")
                md.append(md_table(left))
    else:
        md.append("No data: no calibration group has walks of known length.\n")
    return "\n".join(md)
