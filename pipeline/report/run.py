"""The run page OUT/run.md: what was processed, with status, rates and durations; every failure."""
from __future__ import annotations

from pathlib import Path

from pipeline.report.common import md_escape, md_table, outside_classes_lines, table_exists
from pipeline.text import plural

PAGES = (("steps.md", "Steps and step-length models"), ("pdr.md", "PDR tracks"),
         ("allan.md", "Allan deviation and noise terms"), ("simulate.md", "Sensor grade and PDR error budget"),
         ("classify.md", "Motion-mode classification"))


def render(con, out_dir: Path) -> str:
    """Markdown of the run page, from the `runs` and `recordings` tables."""
    lines = ["# pdr-batch run", ""]
    if table_exists(con, "runs"):
        run = con.execute("select * from runs order by started_at desc limit 1").fetchdf()
        if not run.empty:
            r = run.iloc[0]
            lines += [
                f"- run id: `{r['run_id']}`",
                f"- started: {r['started_at']}, finished: {r['finished_at']}",
                f"- data folder: {md_escape(r.get('data_dir', ''))}",
                f"- configuration: {md_escape(r.get('config_source', ''))} (hash `{r['config_hash']}`), "
                f"code version {md_escape(r['code_version'])}",
                f"- recordings: {int(r['n_recordings'])} — {int(r['n_ok'])} ok, {int(r['n_failed'])} failed; "
                f"of the ok, {int(r['n_skipped'])} unchanged since the last run (reused)",
                "",
            ]
    links = [f"[{title}]({name})" for name, title in PAGES]
    lines += ["Pages: " + " · ".join(links), ""]
    lines += _checks(con)
    if not table_exists(con, "recordings"):
        return "\n".join(lines + ["No recordings table in this database.", ""])
    recs = con.execute("""
        select recording_id, status, placement, activity, purpose, fs_hz, n_samples, duration_s,
               has_gyro, n_gaps, missing_fraction, warnings, error
        from recordings order by status desc, recording_id""").fetchdf()
    lines += ["## Recordings", ""]
    shown = recs[["recording_id", "status", "placement", "activity", "purpose", "fs_hz", "n_samples",
                  "duration_s", "has_gyro", "n_gaps"]].copy()
    shown = shown.rename(columns={"fs_hz": "rate (Hz)", "duration_s": "duration (s)", "n_samples": "samples",
                                  "has_gyro": "gyro", "n_gaps": "gaps"})
    lines += [md_table(shown, digits=4), ""]
    failed = recs[recs["status"] != "ok"]
    lines += [f"## Failures ({len(failed)})", ""]
    if failed.empty:
        lines += ["Every recording was processed.", ""]
    for row in failed.itertuples(index=False):
        error = (row.error or "").split(" Traceback")[0]
        lines += [f"- **{md_escape(row.recording_id)}**: {md_escape(error)}"]
        if isinstance(row.warnings, str) and row.warnings:
            lines += [f"  - warnings: {md_escape(row.warnings)}"]
    lines.append("")
    warned = recs[(recs["status"] == "ok") & recs["warnings"].notna()]
    lines += [f"## Warnings ({plural(len(warned), 'recording')})", ""]
    if warned.empty:
        lines += ["No warnings.", ""]
    for row in warned.itertuples(index=False):
        lines += [f"- **{md_escape(row.recording_id)}**: {md_escape(row.warnings)}"]
    lines.append("")
    outside = outside_classes_lines(con, isolated=False)
    if outside:
        lines += [f"## Motion outside the trained classes ({plural(len(outside), 'recording')})", "",
                  "Recordings without labels are classified window by window (classify.md), and a classifier "
                  "can only choose among the modes it was trained on:", "", *outside, ""]
    lines += _timings(con)
    return "\n".join(lines)


def _checks(con) -> list[str]:
    """The section on the contract's checks: every broken rule is an error."""
    if not table_exists(con, "checks"):
        return ["## Checks", "", "**Error**: this database has no `checks` table; the checks did not run.", ""]
    checks = con.execute("select rule, table_name, n_failing, example from checks order by rule").fetchdf()
    broken = checks[checks["n_failing"] > 0]
    lines = [f"## Checks ({len(checks)} rules, {len(broken)} broken)", ""]
    if broken.empty:
        return lines + [f"Every rule of the column contract (`pipeline/schema.py`) and `sql/checks/` holds "
                        f"({len(checks)} rules).", ""]
    for row in broken.itertuples(index=False):
        lines.append(f"- **Error**: {md_escape(row.rule)} — {int(row.n_failing)} failing: {md_escape(row.example)}")
    return lines + [""]


def _timings(con) -> list[str]:
    """The `stage_timings` of the run, summed per stage (per-recording stages: also median and
    slowest recording)."""
    if not table_exists(con, "stage_timings"):
        return []
    df = con.execute("""
        select phase, stage, sum(seconds) as total_s, nullif(count(recording_id), 0) as recordings,
               median(seconds) filter (where recording_id is not null) as median_s,
               max(seconds) as max_s, arg_max(recording_id, seconds) as slowest,
               max(max_rss_mb) as rss_mb
        from stage_timings
        where run_id = (select max(run_id) from stage_timings)
        group by phase, stage
        order by case phase when 'run' then 0 when 'recording' then 1 when 'set' then 2 else 3 end,
                 total_s desc""").fetchdf()
    if df.empty:
        return []
    work = df.loc[df["phase"] != "run", "total_s"].sum()
    df["share (%)"] = [100 * t / work if p != "run" and work > 0 else float("nan")
                       for p, t in zip(df["phase"], df["total_s"], strict=True)]
    shown = df[["phase", "stage", "total_s", "share (%)", "recordings", "median_s", "max_s", "slowest",
                "rss_mb"]].rename(
        columns={"total_s": "total (s)", "median_s": "median per recording (s)", "max_s": "max (s)",
                 "slowest": "slowest recording", "rss_mb": "peak memory (MB)"})
    return ["## Time per stage", "",
            "Wall-clock seconds of this run (`stage_timings`); per-recording stages are summed over the "
            "recordings processed in this run (in parallel workers, so the sum can exceed the wall clock); "
            "share is of the summed stage time; peak memory is the largest resident set of a process that ran "
            "the stage, up to the stage's end.", "",
            md_table(shown, digits=3), ""]
