"""The classifier's outside-the-trained-classes test on real windows (a results.duckdb of a labelled run).

A: every third recording of each class held out, the rest trained (three rotations): the share of
held-out windows of trained classes flagged outside (false alarms); A2 the same with each subject
held out in turn (when the manifest names subjects). B: each class left out of
training entirely: the share of its windows flagged (detections).

    python bench/eval_novelty.py reports/st-har/results.duckdb
"""
import sys
from pathlib import Path

import duckdb
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.classify import ClassifyParams, outside_trained_classes, select_features  # noqa: E402

db = sys.argv[1]
con = duckdb.connect(db, read_only=True)
wf = con.execute("select w.*, r.subject from window_features w join recordings r using (recording_id)").fetchdf()
wf = wf[wf["label"].notna()].reset_index(drop=True)
p = ClassifyParams()
cols = select_features(wf, p)
wf = wf[np.all(np.isfinite(wf[cols].to_numpy(float)), axis=1)].reset_index(drop=True)
recs = sorted(wf.recording_id.unique())
rec = wf["recording_id"].astype(str).to_numpy()
classes = sorted(wf.label.unique())
print(db, len(wf), "windows", len(recs), "recordings", classes)
# A: held-out recordings of trained classes (every 3rd recording of each class held out, 3 rotations)
fa, n = 0, 0
for k in range(3):
    test = set()
    for c in classes:
        rc = sorted(wf[wf.label == c].recording_id.unique())
        test |= set(rc[k::3])
    te = wf.recording_id.isin(test).to_numpy()
    out = outside_trained_classes(wf[cols].to_numpy(float)[~te], wf.label.to_numpy(str)[~te],
                                  wf[cols].to_numpy(float)[te], cols, p, groups=rec[~te])
    fa += int(out.sum())
    n += out.size
print(f"A held-out recordings of trained classes: {fa}/{n} windows outside = {fa / n:.3f}")
# A2: leave one subject out (when the recordings name subjects): the test person is never trained on
subjects = sorted(wf["subject"].dropna().unique())
if len(subjects) >= 2:
    fa, n = 0, 0
    for subj in subjects:
        te = (wf["subject"] == subj).to_numpy()
        if len(set(wf.label[~te])) < 2:
            continue
        out = outside_trained_classes(wf[cols].to_numpy(float)[~te], wf.label.to_numpy(str)[~te],
                                      wf[cols].to_numpy(float)[te], cols, p, groups=rec[~te])
        fa += int(out.sum())
        n += out.size
    print(f"A2 leave-one-subject-out ({len(subjects)} subjects): {fa}/{n} windows outside = {fa / max(n, 1):.3f}")
# B: leave one class out entirely
for c in classes:
    te = (wf.label == c).to_numpy()
    if len(set(wf.label[~te])) < 2:
        continue
    out = outside_trained_classes(wf[cols].to_numpy(float)[~te], wf.label.to_numpy(str)[~te],
                                  wf[cols].to_numpy(float)[te], cols, p, groups=rec[~te])
    print(f"B class {c} unseen (trained on {sorted(set(wf.label[~te]))}): {out.sum()}/{out.size} outside = {out.mean():.3f}")
