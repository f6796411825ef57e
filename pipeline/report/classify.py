"""Report page of motion-mode classification (chapter 4): OUT/classify.md.

Reads the tables ``classifier_evaluation``, ``confusion``, ``reject_curve``, ``window_features``
and ``window_predictions`` of OUT/results.duckdb and writes figures into OUT/figures.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.report.common import (  # noqa: E402
    applied_model,
    figures_dir,
    fmt,
    md_escape,
    md_table,
    mode_colors,
    outside_classes_lines,
    query_frame,
    save_figure,
    table_exists,
)
from pipeline.text import plural

SCHEME_TEXT = {
    "loso": "leave-one-subject-out (the test person is never in training)",
    "holdout": "the manifest's fixed train/test split",
    "recording_cv": "recording-grouped stratified k-fold (no window of a test recording in training; the same "
                    "person may appear in other recordings)",
    "per_subject": "individual training: recording-grouped k-fold inside each subject's own recordings "
                   "(subjects with at least 2 recordings and 2 classes)",
    "in_sample": "trained and tested on the same windows (reference only, optimistic)",
}
HONEST_ORDER = ("loso", "holdout", "recording_cv", "per_subject", "in_sample")
MAX_TIMELINES = 30


def _label_colors(labels) -> dict:
    """The label colours of every figure of the page (:func:`pipeline.report.common.mode_colors`)."""
    return dict(mode_colors(labels))


def _evaluation_section(con) -> tuple[str, pd.DataFrame]:
    if not table_exists(con, "classifier_evaluation"):
        return "No classifier evaluation: the table `classifier_evaluation` is missing.\n", pd.DataFrame()
    ev = query_frame(con, "select * from classifier_evaluation")
    if ev.empty:
        return ("No classifier evaluation: fewer than two labelled motion modes among the windows "
                "(label recordings with `activity` or `segments.csv`).\n"), ev
    ev["_o"] = ev["scheme"].map({s: i for i, s in enumerate(HONEST_ORDER)}).fillna(99)
    ev = ev.sort_values(["_o", "scheme", "balanced_accuracy"], ascending=[True, True, False]).drop(columns="_o")
    cols = [c for c in ("scheme", "model", "balanced_accuracy", "accuracy", "reject_threshold", "coverage",
                        "accuracy_accepted", "balanced_accuracy_accepted", "n_windows", "n_recordings", "n_folds")
            if c in ev.columns]
    lines = ["## Evaluation", "",
             "Balanced accuracy is the mean of the per-class recalls (a class with few windows counts as much "
             "as a large one). `accuracy` and `balanced_accuracy` use every window; `coverage` is the fraction "
             "of windows whose maximum posterior reaches `reject_threshold` (partial classification, 4.3) and the "
             "`*_accepted` columns are measured on those windows only.", "",
             md_table(ev[cols], digits=4)]
    if "reason" in ev.columns and ev["reason"].notna().any():
        lines.append("Not evaluated:\n")
        for r in ev[ev["reason"].notna()].itertuples(index=False):
            lines.append(f"- `{md_escape(r.scheme)}`, {md_escape(r.model)}: {md_escape(r.reason)}")
        lines.append("")
    lines.append("Schemes:\n")
    for s in [s for s in HONEST_ORDER if s in set(ev["scheme"])] + sorted(set(ev["scheme"]) - set(HONEST_ORDER)):
        lines.append(f"- `{md_escape(s)}`: {SCHEME_TEXT.get(s, 'see pipeline.classify')}")
    lines.append("")
    # which model wins where
    wins = []
    for s, g in ev.groupby("scheme", sort=False):
        g = g.dropna(subset=["balanced_accuracy"])
        if g.empty:
            continue
        g = g.sort_values("balanced_accuracy", ascending=False)
        best = g.iloc[0]
        # two windows' worth of accuracy: closer than that is a tie, not a win
        tol = 2.0 / float(best["n_windows"]) if "n_windows" in g and best["n_windows"] else 0.0
        tied = g[g["balanced_accuracy"] >= best["balanced_accuracy"] - tol - 1e-12]
        gb = g[g["model"] == "gauss_bayes"]
        if len(tied) > 1:
            names = ", ".join(f"**{md_escape(m)}**" for m in tied["model"])
            lo, hi = fmt(tied["balanced_accuracy"].min(), 4), fmt(best["balanced_accuracy"], 4)
            txt = (f"- `{md_escape(s)}`: {names} tie (balanced accuracy {hi if lo == hi else lo + '–' + hi}, "
                   "within two windows of each other)")
        else:
            txt = (f"- `{md_escape(s)}`: **{md_escape(best['model'])}** wins with balanced accuracy "
                   f"{fmt(best['balanced_accuracy'], 4)}")
        if not gb.empty and best["model"] != "gauss_bayes" and "gauss_bayes" not in set(tied["model"]):
            txt += f" (the chapter's Gaussian Bayes: {fmt(gb['balanced_accuracy'].iloc[0], 4)})"
        if "accuracy_accepted" in g:
            ba = g.sort_values("balanced_accuracy_accepted", ascending=False).iloc[0]
            txt += (f"; on accepted windows {md_escape(ba['model'])} is best "
                    f"({fmt(ba['balanced_accuracy_accepted'], 4)} at coverage {fmt(ba['coverage'], 3)})")
        wins.append(txt)
    if wins:
        lines += ["Which model wins where (models within two windows of the best tie):", "", *wins, ""]
    if "n_recordings" in ev.columns and len(set(ev["n_recordings"].dropna())) > 1:
        per = ev.groupby("scheme", sort=False)["n_recordings"].max()
        lines += ["Schemes are scored on different recordings: "
                  + ", ".join(f"`{md_escape(k)}` {int(v)}" for k, v in per.items())
                  + " (the subject schemes use only recordings with a `subject`; a train/test split only its "
                  "recordings), so compare models within a scheme, not schemes with each other.", ""]
    return "\n".join(lines) + "\n", ev


def _confusion_section(con) -> str:
    if not table_exists(con, "confusion"):
        return "## Confusion matrices\n\nNo data: the table `confusion` is missing.\n"
    cf = query_frame(con, "select * from confusion")
    if cf.empty:
        return "## Confusion matrices\n\nNo data: no labelled window predictions.\n"
    every = "n_rejected" in cf.columns  # a database of pdr-batch 0.1 before n_rejected: accepted only
    if every:
        cf["n_all"] = cf["n"] + cf["n_rejected"]
        text = ("Rows are the true motion mode, columns the most probable predicted one, counted over every window "
                "of each scheme's out-of-sample predictions, as `balanced_accuracy` counts them (the mean over rows "
                "of the diagonal / the row's windows). `of which rejected` says how many of the row's windows fall below "
                "`reject_threshold` (left unclassified by partial classification, 4.3; they are counted in the "
                "row's cells at their most probable label, and left out of the `*_accepted` columns).")
    else:
        cf["n_all"] = cf["n"]
        text = ("Rows are the true motion mode, columns the predicted one, counted over the windows that were "
                "classified (not rejected) in each scheme's out-of-sample predictions.")
    out = ["## Confusion matrices", "", text, ""]
    cf["_o"] = cf["scheme"].map({s: i for i, s in enumerate(HONEST_ORDER)}).fillna(99)
    for (_, scheme, model), g in cf.groupby(["_o", "scheme", "model"], sort=True):
        m = g.pivot_table(index="true_label", columns="predicted_label", values="n_all", aggfunc="sum", fill_value=0)
        labels = sorted(set(m.index) | set(m.columns))
        m = m.reindex(index=labels, columns=labels, fill_value=0).astype(int)
        if every:
            m["of which rejected"] = g.groupby("true_label")["n_rejected"].sum().reindex(labels, fill_value=0).astype(int)
        m.insert(0, "true \\ predicted", m.index)
        out += [f"**{md_escape(model)} — {md_escape(scheme)}**", "", md_table(m.reset_index(drop=True))]
    return "\n".join(out) + "\n"


_MARKERS = ("o", "s", "^", "D", "v", "x", "+")
_LINES = ("-", "--", ":", "-.")


def _reject_section(con, fig_dir: Path) -> str:
    if not table_exists(con, "reject_curve"):
        return "## Partial classification\n\nNo data: the table `reject_curve` is missing.\n"
    rc = query_frame(con, "select * from reject_curve")
    if rc.empty or "coverage" not in rc:
        return "## Partial classification\n\nNo data: no reject curve was computed.\n"
    schemes = [s for s in HONEST_ORDER if s in set(rc["scheme"]) and s != "in_sample"] or sorted(set(rc["scheme"]))
    fig, axes = plt.subplots(1, len(schemes), figsize=(5 * len(schemes), 4), squeeze=False)
    for ax, s in zip(axes[0], schemes, strict=True):
        # each model its own marker, line style and a smaller marker than the one drawn before, so
        # that models with the same points all show (newuser5 N16: lda was hidden under random_forest)
        for i, (model, g) in enumerate(rc[rc["scheme"] == s].groupby("model")):
            g = g.sort_values("threshold")
            ax.plot(g["coverage"], g["accuracy_accepted"], marker=_MARKERS[i % len(_MARKERS)],
                    markersize=max(3.0, 10.0 - 1.5 * i), fillstyle="none", linestyle=_LINES[i % len(_LINES)],
                    label=str(model))
        ax.set_xlabel("coverage (fraction of windows classified)")
        ax.set_ylabel("accuracy on accepted windows")
        ax.set_title(f"reject option — {s}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    figure = save_figure(fig, fig_dir, "classify_reject_curve.png", "coverage vs accuracy", dpi=110)
    main = schemes[0]
    tab = rc[rc["scheme"] == main].pivot_table(index="threshold", columns="model",
                                               values=["coverage", "accuracy_accepted"])
    order = sorted(tab.columns, key=lambda c: (c[1], c[0] != "coverage"))
    tab = tab[order]
    tab.columns = [f"{b} {a}" for a, b in tab.columns]
    tab = tab.reset_index()
    return "\n".join([
        "## Partial classification (reject option, 4.3)", "",
        "A window is left unclassified when its maximum posterior is below the threshold. Raising the threshold "
        "trades coverage for accuracy on the accepted windows. Note that the Gaussian posteriors of eq. 21 are "
        "optimistic (the chapter's 4.3): a threshold near 1 rejects few windows.", "",
        figure, "",
        f"Coverage and accuracy on accepted windows, scheme `{md_escape(main)}`:", "",
        md_table(tab, digits=4), ""])


def _scatter_by_label(ax, df: pd.DataFrame, x: str, y: str, labels, colors) -> None:
    """Scatter windows coloured by label; unlabelled (or straddling) windows in grey beneath."""
    unl = df[df["label"].isna()]
    if len(unl):
        ax.scatter(unl[x], unl[y], s=8, c="lightgrey", label="unlabelled / straddling")
    for lab in labels:
        g = df[df["label"].astype(str) == lab]
        ax.scatter(g[x], g[y], s=10, color=colors[lab], label=lab)


def _feature_figures(con, fig_dir: Path) -> str:
    if not table_exists(con, "window_features"):
        return "## Features\n\nNo data: the table `window_features` is missing.\n"
    wf = query_frame(con, "select * from window_features")
    if wf.empty or "acc_std_ms2" not in wf or "peak_freq_hz" not in wf:
        return "## Features\n\nNo data: no windows with features.\n"
    out = ["## Features (4.2)", "",
           f"{plural(len(wf), 'window')} over {plural(int(wf['recording_id'].nunique()), 'recording')} "
           f"({int(wf['label'].notna().sum())} labelled).", ""]
    labels = sorted(wf["label"].dropna().astype(str).unique())
    colors = _label_colors(labels)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    _scatter_by_label(ax, wf, "acc_std_ms2", "peak_freq_hz", labels, colors)
    ax.set_xscale("log")
    ax.set_xlabel("standard deviation σ of the acceleration norm (m/s²)")
    ax.set_ylabel("peak frequency (Hz)")
    ax.set_title("σ and peak frequency per window (Fig. 11 style)")
    ax.legend(fontsize=8)
    out += [save_figure(fig, fig_dir, "classify_fig11_std_peak.png", "std vs peak frequency", dpi=110), ""]
    proj = query_frame(con, "select label, ld1, ld2 from lda_projection order by recording_id, window_start_s")
    if len(labels) >= 2 and proj.empty:
        out += ["No LDA projection: the labelled windows have no finite feature in common.", ""]
    elif len(labels) >= 2:
        z = proj[["ld1", "ld2"]].to_numpy(float)
        z = z if np.isfinite(z[:, 1]).any() else z[:, :1]
        fig, ax = plt.subplots(figsize=(6, 4.5))
        if z.shape[1] > 1:
            _scatter_by_label(ax, proj, "ld1", "ld2", labels, colors)
            ax.set_xlabel("first linear discriminant (standardised units)")
            ax.set_ylabel("second linear discriminant (standardised units)")
        else:
            bins = np.linspace(np.nanmin(proj["ld1"]), np.nanmax(proj["ld1"]), 40).tolist()
            for lb in labels:
                g = proj[proj["label"].astype(str) == lb]
                ax.hist(g["ld1"], bins=bins, alpha=0.6, color=colors[lb], label=lb)
            ax.set_xlabel("linear discriminant (standardised units; two classes give one direction)")
            ax.set_ylabel("windows")
        ax.set_title("features projected on the best discriminant directions (Fig. 12 style)")
        ax.legend(fontsize=8)
        figure = save_figure(fig, fig_dir, "classify_fig12_lda.png", "LDA projection", dpi=110)
        used = query_frame(con, "select distinct features from classifier_evaluation")["features"].tolist()
        cols = used[0].split(",") if len(used) == 1 and used[0] else []
        out += [f"LDA over the {len(cols)} features used by the classifiers "
                f"({md_escape(', '.join(cols))}; scale features as log10, standardised):", "",
                figure, ""]
    return "\n".join(out) + "\n"


OUTSIDE = "outside the trained classes"


def _timeline_figure(wp: pd.DataFrame, shown: list, labels: list[str], colors: dict, model: str):
    """One row per recording, each on its own time axis (s from its first window), so a 40 s
    recording stays readable beside a 3 h one; returns the matplotlib figure."""
    extra = [m for m in ("unclassified", OUTSIDE) if (wp["mode"] == m).any()]
    fig, axes = plt.subplots(len(shown), 1, figsize=(9, 0.75 * len(shown) + 1.3), squeeze=False)
    for ax, rid in zip(axes[:, 0], shown, strict=True):
        g = wp[wp["recording_id"] == rid].sort_values("window_start_s")
        t0 = float(g["window_start_s"].min())
        end = g["window_end_s"].where(g["window_end_s"].notna(), g["window_start_s"] + 5.0)
        for s, e, m in zip(g["window_start_s"] - t0, end - t0, g["mode"], strict=True):
            ax.barh(0, e - s, left=s, color=colors[m], edgecolor="none", height=0.8)
        ax.set_xlim(0, float((end - t0).max()))
        ax.set_yticks([0])
        ax.set_yticklabels([str(rid)[:40]], fontsize=7)
        ax.tick_params(axis="x", labelsize=7)
        ax.set_ylim(-0.5, 0.5)
    axes[-1, 0].set_xlabel("time from the recording's first window (s; each row has its own scale)")
    names = [*labels, *extra]
    handles = [plt.Rectangle((0, 0), 1, 1, color=colors[m]) for m in names]
    text = {"unclassified": "unclassified (rejected)", OUTSIDE: OUTSIDE}
    axes[0, 0].legend(handles, [text.get(m, m) for m in names], fontsize=8, loc="lower center",
                      ncol=min(len(names), 5), bbox_to_anchor=(0.5, 1.05), frameon=False, title_fontsize=9,
                      title=f"predicted motion mode per window ({model}, trained on all labelled windows)")
    return fig


def _timeline_section(con, fig_dir: Path) -> str:
    head = "## Motion modes of unlabelled recordings"
    if not table_exists(con, "window_predictions"):
        return f"{head}\n\nNo data: the table `window_predictions` is missing.\n"
    # windows of the recordings without labels (a labelled recording's straddling windows are
    # predicted too, but its segments already say what it is)
    wp = query_frame(con, """
        select p.* from window_predictions p
        join recording_labels l using (recording_id)
        where p.scheme = 'applied' and not l.has_labels""")
    if wp.empty:
        n_unl = (con.execute("select count(*) from recording_labels where not has_labels").fetchall()[0][0]
                 if table_exists(con, "recording_labels") else 0)
        if n_unl:  # nothing labelled to train on (newuser5 N16: the page said there was nothing to classify)
            return (f"{head}\n\n{n_unl} recording(s) without labels, but no classifier could be trained: the "
                    "folder's labels name fewer than two motion modes (label some recordings with `activity` or "
                    "`segments.csv`). Every step of those recordings is used (steps.md, `unclassified`).\n")
        return f"{head}\n\nNo recording without labels to classify.\n"
    models = list(dict.fromkeys(wp["model"]))
    model = applied_model(con, models)
    wp = wp[wp["model"] == model].copy()
    if "window_end_s" not in wp:
        wp["window_end_s"] = np.nan
    wp["rejected"] = wp["rejected"].fillna(True).astype(bool)
    outside = (wp["outside_classes"].fillna(False).astype(bool) if "outside_classes" in wp
               else pd.Series(False, index=wp.index))
    wp["mode"] = np.where(wp["rejected"] | wp["predicted_label"].isna(), "unclassified",
                          wp["predicted_label"].astype(str))
    wp.loc[(outside & wp["rejected"]).to_numpy(), "mode"] = OUTSIDE  # a sustained stretch: no mode
    recs = sorted(wp["recording_id"].unique())
    shown = recs[:MAX_TIMELINES]
    labels = sorted(set(wp["mode"]) - {"unclassified", OUTSIDE})
    trained = (set(query_frame(con, "select distinct label from window_features where label is not null")["label"])
               if table_exists(con, "window_features") else set())
    colors = _label_colors(set(labels) | {str(x) for x in trained})  # the feature figures' colours
    colors["unclassified"] = (0.85, 0.85, 0.85, 1.0)
    colors[OUTSIDE] = (0.35, 0.35, 0.35, 1.0)
    figure = save_figure(_timeline_figure(wp, shown, labels, colors, model), fig_dir, "classify_timeline.png",
                         "motion-mode timeline", dpi=110, bbox_inches="tight")
    wp["dur"] = wp["window_end_s"].fillna(wp["window_start_s"] + 5.0) - wp["window_start_s"]
    summ = wp.pivot_table(index="recording_id", columns="mode", values="dur", aggfunc="sum", fill_value=0.0)
    summ = summ.div(summ.sum(axis=1), axis=0).reset_index()
    summ.columns = ["recording_id", *[f"{c} (fraction of time)" for c in summ.columns[1:]]]
    more = f" (the first {MAX_TIMELINES} of {len(recs)} shown)" if len(recs) > MAX_TIMELINES else ""
    outside_lines = outside_classes_lines(con)
    if outside_lines:
        serious = bool(outside_classes_lines(con, isolated=False))
        head_line = ("**Warning:** motion outside the trained classes:" if serious
                     else "**Note:** single windows unlike every trained class:")
        outside_lines = [head_line, "", *outside_lines, ""]
    placement_lines = _placement_lines(con, recs)
    return "\n".join([
        head, "",
        *placement_lines,
        f"Windows without a label are classified by `{md_escape(model)}` trained on every labelled window; a "
        f"window below the reject threshold is left unclassified, and so is a window unlike every trained "
        f"class ({OUTSIDE}: `window_predictions.outside_classes`, `[classify] novelty_level`); 4.4: walking "
        f"windows enable PDR{more}.", "",
        figure, "", *outside_lines,
        md_table(summ, digits=3), ""])


def _placement_lines(con, recs: list[str]) -> list[str]:
    """A warning for unlabelled recordings whose placement made few of the training windows: the
    model learnt mostly another placement's motion (a wrist's walking is not a lower back's)."""
    if not (table_exists(con, "window_features") and table_exists(con, "recordings")):
        return []
    if "placement" not in {d[0] for d in con.execute("select * from recordings limit 0").description}:
        return []  # a database from before the column contract
    train = query_frame(con, """
        select coalesce(r.placement, '(none)') as placement, count(*) as n
        from window_features w join recordings r using (recording_id)
        where w.label is not null group by 1 order by n desc, placement""")
    if train.empty or set(train["placement"]) == {"(none)"}:  # no training placement known: nothing to compare
        return []
    total = int(train["n"].sum())
    counts = dict(zip(train["placement"], train["n"].astype(int), strict=True))
    own = query_frame(con, "select recording_id, placement from recordings where placement is not null")
    own = own[own["recording_id"].isin(recs)]
    few = [(r, p) for r, p in zip(own["recording_id"], own["placement"], strict=True) if counts.get(p, 0) < total / 2]
    if not few:
        return []
    mix = ", ".join(f"{md_escape(p)} {n}" for p, n in counts.items())
    return ["**Warning:** classified by a model trained mostly on windows of other placements (training windows: "
            f"{mix} of {total}): " + "; ".join(f"{md_escape(r)} ({md_escape(p)})" for r, p in few[:10])
            + (f" and {len(few) - 10} more" if len(few) > 10 else "")
            + ". Motion looks different at another placement (a wrist's walking is not a lower back's), so their "
            "modes and the steps kept for PDR may be wrong: label a few recordings of that placement, or run them "
            "in a folder of their own.", ""]


def render(con, out_dir: Path) -> str:
    """Markdown of the classification page; figures go to out_dir/figures."""
    fig_dir = figures_dir(Path(out_dir))
    parts = ["# Motion-mode classification (chapter 4)", "",
             "Windows of the acceleration norm (eq. 6) are described by the features of 4.2 and classified by the "
             "chapter's Gaussian class models with equal priors (eq. 20–22, `gauss_bayes`), the same classifier on "
             "the LDA-compressed features (`lda_gauss_bayes`), and two scikit-learn baselines (`lda`, "
             "`random_forest`). Windows straddling two labels are not used for training or scoring.", ""]
    ev_md, _ = _evaluation_section(con)
    parts.append(ev_md)
    for section in (_confusion_section(con), _reject_section(con, fig_dir), _feature_figures(con, fig_dir),
                    _timeline_section(con, fig_dir)):
        parts.append(section)
    return "\n".join(parts)
