"""Numpy oracle of the step-length stages (sql/040_step_length_models.sql, 045_step_length_honest.sql).

Test-only: the pipeline computes these in SQL. eq. 14 (K), eq. 15 (distance), eq. 16 (error),
leave-one-walk-out, and the selection-honest nested leave-one-walk-out of step_length_honest.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.signal.steps import PATTERNS, Q_VALUES


def fit_K(sum_pq_per_walk, distance_per_walk) -> float:
    """Scaling factor of the step-length model (eq. 14, for walks of unequal length).

    K = Σ_i s_i / Σ_i Σ_k p(k_i)^q; with n_w equal walks of length s_w this is eq. 14 exactly.

    Parameters
    ----------
    sum_pq_per_walk : (n_w,) Σ_k p^q of each walk (unit of p to the power q)
    distance_per_walk : (n_w,) known distance s_i of each walk, m

    Returns
    -------
    K, m per (unit of p)^q
    """
    s = np.asarray(sum_pq_per_walk, float)
    d = np.asarray(distance_per_walk, float)
    if s.shape != d.shape or s.size == 0:
        raise ValueError("sum_pq_per_walk and distance_per_walk must be non-empty and of equal length")
    den = s.sum()
    if not den > 0:
        raise ValueError("the sum of p^q over all walks must be > 0")
    return float(d.sum() / den)  # eq. 14


def estimate_distance(K: float, sum_pq_per_walk) -> np.ndarray:
    """Distance estimate of each walk, m (eq. 15): ŝ_i = K Σ_k p(k_i)^q."""
    return K * np.asarray(sum_pq_per_walk, float)  # eq. 15


def relative_error(estimated_m, true_m) -> float:
    """Accumulated relative distance error (eq. 16, for unequal walks: Σ|ŝ_i − s_i| / Σ s_i)."""
    e = np.asarray(estimated_m, float)
    s = np.asarray(true_m, float)
    return float(np.sum(np.abs(e - s)) / np.sum(s))  # eq. 16


def loo_estimates(sum_pq_per_walk, distance_per_walk) -> np.ndarray:
    """Leave-one-walk-out distance estimates, m: walk i predicted with K fitted on the others.

    Returns NaN for every walk when there is only one walk.
    """
    s = np.asarray(sum_pq_per_walk, float)
    d = np.asarray(distance_per_walk, float)
    out = np.full(s.size, np.nan)
    if s.size < 2:
        return out
    for i in range(s.size):
        m = np.arange(s.size) != i
        out[i] = fit_K(s[m], d[m]) * s[i]  # eq. 14 without walk i, then eq. 15
    return out


def step_sums(steps: pd.DataFrame, pattern: str, q: float) -> float:
    """Σ_k p(k)^q over the steps of one walk (rows with NaN pattern are skipped)."""
    if pattern not in PATTERNS:
        raise ValueError(f"pattern must be one of {PATTERNS}, got {pattern!r}")
    v = steps[pattern].to_numpy(float)
    v = v[np.isfinite(v)]
    return float(np.sum(np.power(np.maximum(v, 0.0), q)))


def rank_models(walk_steps: dict, distances: dict, groups: dict | None = None) -> pd.DataFrame:
    """Fit and rank every (pattern, q) model per calibration group (numpy oracle of sql/).

    Parameters
    ----------
    walk_steps : {walk_id: steps DataFrame of that walk (patterns p1…p6)}
    distances : {walk_id: known distance, m}
    groups : {walk_id: calibration group}; default one group "all"

    Returns
    -------
    DataFrame calibration_group, pattern, q, K, rel_error_in_sample, rel_error_loo, rank
    (1 = lowest leave-one-out error within the group).
    """
    groups = groups or {w: "all" for w in walk_steps}
    rows = []
    for grp in sorted(set(groups.values())):
        walks = [w for w in walk_steps if groups[w] == grp and w in distances]
        if not walks:
            continue
        dist = np.array([distances[w] for w in walks], float)
        for pat in PATTERNS:
            for q in Q_VALUES:
                sums = np.array([step_sums(walk_steps[w], pat, q) for w in walks])
                K = fit_K(sums, dist)
                ins = relative_error(estimate_distance(K, sums), dist)
                loo = loo_estimates(sums, dist)
                rows.append((grp, pat, q, K, ins, relative_error(loo, dist) if len(walks) > 1 else np.nan))
    df = pd.DataFrame(rows, columns=["calibration_group", "pattern", "q", "K", "rel_error_in_sample", "rel_error_loo"])
    df["rank"] = df.groupby("calibration_group")["rel_error_loo"].rank(method="first").astype("Int64")
    return df.sort_values(["calibration_group", "rank"]).reset_index(drop=True)


def selection_honest(walk_steps: dict, distances: dict, groups: dict, min_group_walks: int = 3,
                     model_average: int = 1, model_scope: str = "group") -> dict:
    """Nested leave-one-walk-out estimate of each walk (m), as sql/045_step_length_honest.sql.

    For walk h: every model is scored on the walks other than h of h's model group (its group, or
    all walks when the group has fewer than ``min_group_walks``), each of them predicted with K
    fitted without it and without h; the ``model_average`` best are kept (ties: pattern, then the
    larger q), fitted without h (eq. 14) on h's K group (its own group when it has another walk,
    else all walks) and their estimates of h (eq. 15) averaged. With ``model_scope="shared"`` a
    group's ranking also adds the other groups' leave-one-out errors.
    Returns {walk_id: (model_group, estimate_m or nan)}.
    """
    walks = [w for w in walk_steps if w in distances]
    size = {g: sum(groups[w] == g for w in walks) for g in set(groups[w] for w in walks)}
    mgroup = {w: groups[w] if size[groups[w]] >= min_group_walks else "(pooled)" for w in walks}
    models = [(p, q) for p in PATTERNS for q in Q_VALUES]
    sums = {(w, m): step_sums(walk_steps[w], *m) for w in walks for m in models}

    def K(train, m):
        return sum(distances[j] for j in train) / sum(sums[(j, m)] for j in train)

    def group_loo_abs(g, m):
        members = [j for j in walks if groups[j] == g]
        if len(members) < 2:
            return 0.0, 0.0
        err = sum(abs(K([k for k in members if k != i], m) * sums[(i, m)] - distances[i]) for i in members)
        return err, sum(distances[i] for i in members)

    out = {}
    for h in walks:
        pool = [j for j in walks if j != h and (mgroup[h] == "(pooled)" or groups[j] == groups[h])]
        scores = []
        for m in models:
            if len(pool) < 2:
                break
            err = sum(abs(K([k for k in pool if k != i], m) * sums[(i, m)] - distances[i]) for i in pool)
            den = sum(distances[i] for i in pool)
            if model_scope == "shared" and mgroup[h] != "(pooled)":
                for g in size:
                    if g != groups[h]:
                        e, d = group_loo_abs(g, m)
                        err, den = err + e, den + d
            scores.append((err / den, m[0], -m[1], m))
        if not scores:
            out[h] = (mgroup[h], float("nan"))
            continue
        best = [s[3] for s in sorted(scores)[:model_average]]
        own = [j for j in walks if j != h and groups[j] == groups[h]]
        train = own if own else [j for j in walks if j != h]  # a small group's K from its own walks
        out[h] = (mgroup[h], float(np.mean([K(train, m) * sums[(h, m)] for m in best])))
    return out
