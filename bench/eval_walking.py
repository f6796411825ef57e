"""Chapter 4.4 on real recordings: classify unlabelled recordings, keep only their walking steps.

Takes the manifests of ``data/manifests/make_manifests.py``, removes the labels of a part of the
recordings (their ``activity`` and their segments), runs the whole pipeline, and compares the
steps each unlabelled recording kept for PDR (table ``pdr_steps``) with what its hidden labels
say:

- IPOL (lower back, stationary – 20 m walk – stationary): the odd-numbered subjects lose their
  labels; a kept step is right when its midpoint lies in the hidden walking (trial) segment.
  Printed: steps detected, kept, kept inside the trial (recall of the trial's steps), kept outside.
- ST HAR (wrist, whole files of one activity): every third file loses its activity; printed per
  hidden activity: steps detected and steps kept (walking files should keep theirs, running and
  stationary files should not).

The classifier trains on the recordings that kept their labels (the ``applied`` scheme).

Usage:
    python data/manifests/make_manifests.py /tmp/man --sets ipol st-har
    python bench/eval_walking.py /tmp/man [--out /tmp/eval_walking]
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import duckdb
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.run import run_pipeline  # noqa: E402


def _unlabel(src: Path, dst: Path, hide) -> pd.DataFrame:
    """Copy a manifest folder (the raw link too) with the labels of recordings ``hide(row)`` removed."""
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    for p in src.iterdir():
        if p.is_symlink():
            (dst / p.name).symlink_to(p.resolve())
        elif p.name not in ("recordings.csv", "segments.csv"):
            shutil.copy(p, dst / p.name)
    rec = pd.read_csv(src / "recordings.csv", dtype=str, keep_default_na=False)
    hidden = rec[rec.apply(hide, axis=1)]["recording_id"].tolist()
    truth = rec.set_index("recording_id")["activity"].to_dict()
    rec.loc[rec["recording_id"].isin(hidden), "activity"] = ""
    rec.to_csv(dst / "recordings.csv", index=False)
    seg = None
    if (src / "segments.csv").exists():
        seg = pd.read_csv(src / "segments.csv", dtype=str, keep_default_na=False)
        seg[~seg["recording_id"].isin(hidden)].to_csv(dst / "segments.csv", index=False)
    out = pd.DataFrame({"recording_id": hidden, "activity": [truth[r] for r in hidden]})
    out.attrs["segments"] = seg
    return out


def ipol(man: Path, work: Path) -> None:
    hidden = _unlabel(man / "ipol", work / "ipol_data", lambda r: int(r["subject"].lstrip("S")) % 2 == 1)
    run_pipeline(work / "ipol_data", work / "ipol_out", progress=False)
    seg = hidden.attrs["segments"]
    trial = seg[(seg["label"] == "walking") & seg["recording_id"].isin(hidden["recording_id"])]
    con = duckdb.connect(str(work / "ipol_out" / "results.duckdb"), read_only=True)
    con.register("trial", trial.astype({"start_s": float, "end_s": float}))
    r = con.execute("""
        with s as (select s.recording_id, (s.t_start_s + s.t_end_s) / 2 as mid,
                          exists (select 1 from pdr_steps p where p.recording_id = s.recording_id
                                  and p.step_index = s.step_index) as kept
                   from steps s join trial t using (recording_id)),
             inside as (select s.*, exists (select 1 from trial t where t.recording_id = s.recording_id
                                            and s.mid >= t.start_s and s.mid < t.end_s) as in_trial from s)
        select count(*) as detected, sum(kept::int) as kept,
               sum((kept and in_trial)::int) as kept_in_trial, sum(in_trial::int) as detected_in_trial,
               sum((kept and not in_trial)::int) as kept_outside, sum((not in_trial)::int) as detected_outside,
               count(distinct recording_id) as recordings
        from inside""").fetchdf().iloc[0]
    modes = con.execute("select mode_source, count(distinct recording_id) from pdr_steps group by 1").fetchall()
    lost = con.execute("""
        select s.recording_id, least((s.t_start_s + s.t_end_s) / 2 - t.start_s,
                                     t.end_s - (s.t_start_s + s.t_end_s) / 2) as from_edge_s
        from steps s join trial t using (recording_id)
        where (s.t_start_s + s.t_end_s) / 2 >= t.start_s and (s.t_start_s + s.t_end_s) / 2 < t.end_s
          and not exists (select 1 from pdr_steps p where p.recording_id = s.recording_id
                          and p.step_index = s.step_index)""").fetchdf()
    con.close()
    print(f"IPOL, {int(r.recordings)} recordings of odd subjects without labels (mode_source {dict(modes)}):")
    print(f"  steps detected {int(r.detected)}, kept for PDR {int(r.kept)}; inside the hidden trial "
          f"{int(r.kept_in_trial)} of {int(r.detected_in_trial)} kept "
          f"({100 * r.kept_in_trial / max(r.detected_in_trial, 1):.1f}%); outside it "
          f"{int(r.kept_outside)} of {int(r.detected_outside)} kept")
    far = lost[lost["from_edge_s"] > 3.0]
    by_subject = far["recording_id"].str.extract(r"_(\d+)-")[0].value_counts().to_dict()
    print(f"  trial steps left out: {len(lost) - len(far)} within 3 s of a trial edge (window resolution), "
          f"{len(far)} farther (by subject: {by_subject})")


def st_har(man: Path, work: Path) -> None:
    counter = {"i": 0}

    def every_third(row) -> bool:
        counter["i"] += 1
        return counter["i"] % 3 == 0

    hidden = _unlabel(man / "st-har", work / "sthar_data", every_third)
    run_pipeline(work / "sthar_data", work / "sthar_out", progress=False)
    con = duckdb.connect(str(work / "sthar_out" / "results.duckdb"), read_only=True)
    con.register("hidden", hidden)
    r = con.execute("""
        select h.activity as hidden_activity, count(distinct h.recording_id) as recordings,
               (select count(*) from steps s where s.recording_id in
                    (select recording_id from hidden g where g.activity = h.activity)) as detected,
               (select count(*) from pdr_steps p where p.recording_id in
                    (select recording_id from hidden g where g.activity = h.activity)) as kept
        from hidden h group by 1 order by 1""").fetchdf()
    mi = con.execute("""
        select h.activity as hidden_activity, m.label, round(sum(m.end_s - m.start_s), 1) as seconds
        from motion_intervals m join hidden h using (recording_id) group by all order by 1, 2""").fetchdf()
    con.close()
    print(f"ST HAR, every third file without its activity ({len(hidden)} files):")
    print(r.to_string(index=False))
    print("  time classified per mode in those files (s):")
    print(mi.to_string(index=False))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("manifests", type=Path, help="folder written by data/manifests/make_manifests.py")
    ap.add_argument("--out", type=Path, default=Path("/tmp/eval_walking"))
    ap.add_argument("--sets", nargs="*", default=["ipol", "st-har"], choices=["ipol", "st-har"])
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if "ipol" in a.sets:
        ipol(a.manifests, a.out)
    if "st-har" in a.sets:
        st_har(a.manifests, a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
