"""Motion-mode classification of windows (chapter 4): Gaussian Bayes, LDA, baselines, evaluation.

The chapter's classifier (4.1) models each class j by a multivariate normal density of the
feature vector z (eq. 20), takes EQUAL prior probabilities P(C = j) = 1/r (the training data are
not used for the priors), and returns the posterior by Bayes' theorem

    P(C = j | z) = p_{z|j} P(C = j) / p_z,   p_z = Σ_i p_{z|i} P(C = i)      (eq. 21–22)

(eq. 21 as printed has p_{z_j} in its denominator; the denominator is the total density p_z of
eq. 22). The decision is the class of maximum posterior; with the reject option of 4.3 (partial
classification) a window whose maximum posterior is below a threshold is not classified.

Small training sets make the class covariances singular or noisy, so each class covariance is
shrunk towards a target (Friedman's regularised discriminant analysis):
Σ_j(λ) = (1 − λ) S_j + λ T_j, T_j = the pooled within-class covariance (``"pooled"``) or the
diagonal of S_j (``"diag"``), plus ``var_floor`` on the diagonal (features are standardised, so
the floor is in units of the feature's total variance). λ = 0 and var_floor = 0 is plain QDA.

Features go through a pipeline: log10 of the positive scale features (variances, powers,
amplitudes, ranges — chapter 4.1 warns the Gaussian model is invalid for a variance; its log is
close to Gaussian), then standardisation, then the classifier.

Evaluation schemes (``scheme`` column):

* ``loso`` — leave one subject out (needs ≥ 2 subjects): the classifier never sees the test
  person; the honest figure for a new user.
* ``holdout`` — the manifest's fixed ``split`` (train / test).
* ``recording_cv`` — grouped, class-stratified k-fold with the *recording* as the group: no
  window of a test recording is in training (adjacent windows of one recording are strongly
  correlated, so window-level k-fold would be optimistic). It cannot rule out that the same
  person, device or session appears in other recordings of the training folds (ST HAR has no
  subject ids), so it is an upper bound on what a new user gets.
* ``per_subject`` — the chapter's "individual training": for each subject with ≥ 2 recordings
  and ≥ 2 classes, recording-grouped k-fold inside that subject's own recordings (a subject with
  one class would train a model that can only say that class: it would score 1 and mean nothing).
* ``in_sample`` — trained and tested on the same windows; for reference only (optimistic).
* ``applied`` — trained on every labelled window, predicting the unlabelled windows. A window
  unlike every trained class (``outside_classes``: its Mahalanobis distance to each class model of
  eq. 20 beyond what the class's own training windows reach, see :func:`outside_trained_classes`)
  is flagged, and rejected when it lies in a sustained stretch (``SUSTAINED_OUTSIDE_WINDOWS``
  consecutive windows, or the whole recording; shorter runs are transitions, mixtures of two modes,
  and keep their mode): the classifier can only choose among the classes it was trained on, so a
  standing log of a folder labelled only walking and running would otherwise come out "walking".
"""
from __future__ import annotations

import logging
import warnings
from typing import Callable

import numpy as np
import pandas as pd
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, ClassifierMixin, TransformerMixin
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import LeaveOneGroupOut, StratifiedGroupKFold
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from pipeline.classify_params import MODELS, ClassifyParams
from pipeline.signal.features import FEATURES, SCALE_FEATURES
from pipeline.signal.runs import true_runs

# scikit-learn's Ledoit-Wolf shrinkage (LDA, shrinkage="auto") warns "Only one sample available"
# for a class with a single window in a training set; that class's scatter is then zero, which
# LDA's pooled covariance handles. Printed 16 times a run between the pipeline's dated lines, it
# read as a problem with the user's data (newuser4 N11).
warnings.filterwarnings("ignore", message="Only one sample available", category=UserWarning)


class GaussianBayes(ClassifierMixin, BaseEstimator):
    """The chapter's Gaussian class-model classifier with equal priors (eq. 20–22).

    Parameters
    ----------
    shrinkage : λ in [0, 1]; Σ_j = (1 − λ) S_j + λ T_j + var_floor·I.
    shrinkage_target : ``pooled`` (pooled within-class covariance) or ``diag`` (diag of S_j).
    var_floor : ridge added to the diagonal, in the features' units squared.
    priors : ``equal`` (the chapter: P(C = j) = 1/r) or ``empirical`` (class frequencies).
    ddof : class covariances are scatter / (n_j − ddof): 1 unbiased (default), 0 maximum likelihood.

    Attributes (after fit)
    ----------------------
    classes_, means_ (r, q), covariances_ (r, q, q), log_priors_ (r,).
    """

    def __init__(self, shrinkage: float = 0.1, shrinkage_target: str = "pooled", var_floor: float = 1e-3,
                 priors: str = "equal", ddof: int = 1):
        self.shrinkage = shrinkage
        self.shrinkage_target = shrinkage_target
        self.var_floor = var_floor
        self.priors = priors
        self.ddof = ddof

    def fit(self, X, y):
        X = np.asarray(X, dtype=float)
        y = np.asarray(y)
        if X.ndim != 2 or X.shape[0] != y.shape[0]:
            raise ValueError(f"X must be (n, q) and y (n,), got {X.shape} and {y.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X contains NaN or infinite feature values")
        if not (0.0 <= self.shrinkage <= 1.0):
            raise ValueError(f"shrinkage must be in [0, 1], got {self.shrinkage!r}")
        if self.shrinkage_target not in ("pooled", "diag"):
            raise ValueError(f"shrinkage_target must be 'pooled' or 'diag', got {self.shrinkage_target!r}")
        if self.priors not in ("equal", "empirical"):
            raise ValueError(f"priors must be 'equal' or 'empirical', got {self.priors!r}")
        if self.ddof not in (0, 1):
            raise ValueError(f"ddof must be 0 or 1, got {self.ddof!r}")
        self.classes_, yi = np.unique(y, return_inverse=True)
        r, q = len(self.classes_), X.shape[1]
        self.n_features_in_ = q
        means = np.zeros((r, q))
        scatter = np.zeros((r, q, q))
        counts = np.bincount(yi, minlength=r)
        for j in range(r):
            Xj = X[yi == j]
            means[j] = Xj.mean(axis=0)
            d = Xj - means[j]
            scatter[j] = d.T @ d
        dof = max(int(counts.sum()) - r, 1)
        pooled = scatter.sum(axis=0) / dof
        covs = np.zeros((r, q, q))
        for j in range(r):
            if counts[j] >= 2:
                S = scatter[j] / (counts[j] - self.ddof)  # class covariance estimate of eq. 20
            else:
                S = pooled.copy()  # one training window: only the pooled shape is available
            T = pooled if self.shrinkage_target == "pooled" else np.diag(np.diag(S))
            covs[j] = (1.0 - self.shrinkage) * S + self.shrinkage * T + self.var_floor * np.eye(q)
        self.means_ = means
        self.covariances_ = covs
        if self.priors == "equal":
            self.log_priors_ = np.full(r, -np.log(r))  # equal priors P(C = j) = 1/r (chapter 4.1)
        else:
            self.log_priors_ = np.log(counts / counts.sum())
        self._chol = []
        self._logdet = np.zeros(r)
        for j in range(r):
            try:
                L = np.linalg.cholesky(covs[j])
            except np.linalg.LinAlgError as exc:
                raise ValueError(
                    f"covariance of class {self.classes_[j]!r} is singular ({counts[j]} training windows, "
                    f"{q} features): raise shrinkage or var_floor"
                ) from exc
            self._chol.append(L)
            self._logdet[j] = 2.0 * np.sum(np.log(np.diag(L)))
        return self

    def class_mahalanobis(self, X) -> np.ndarray:
        """(z − μ_j)ᵀ Σ_j⁻¹ (z − μ_j), the squared Mahalanobis distance in eq. 20's exponent, (n, r)."""
        X = np.asarray(X, dtype=float)
        out = np.empty((X.shape[0], len(self.classes_)))
        for j, L in enumerate(self._chol):
            d = np.linalg.solve(L, (X - self.means_[j]).T)  # L⁻¹ (z − μ_j)
            out[:, j] = np.sum(d * d, axis=0)
        return out

    def class_log_density(self, X) -> np.ndarray:
        """log p_{z|j}: log of the normal density of eq. 20 for every class, (n, r)."""
        q = np.asarray(X).shape[1]
        maha = self.class_mahalanobis(X)
        return -0.5 * (maha + self._logdet[None, :] + q * np.log(2.0 * np.pi))  # eq. 20

    def predict_log_proba(self, X) -> np.ndarray:
        """log P(C = j | z) by eq. 21–22 in log space."""
        joint = self.class_log_density(X) + self.log_priors_  # log p_{z|j} P(C=j), eq. 21 numerator
        return joint - logsumexp(joint, axis=1, keepdims=True)  # ÷ p_z of eq. 22

    def predict_proba(self, X) -> np.ndarray:
        return np.exp(self.predict_log_proba(X))

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_log_proba(X), axis=1)]  # maximum posterior


class LogScale(TransformerMixin, BaseEstimator):
    """log10 of the columns ``columns`` (indices), floored at ``floor`` (positive scale features)."""

    def __init__(self, columns: tuple[int, ...] = (), floor: float = 1e-12):
        self.columns = columns
        self.floor = floor

    def fit(self, X, y=None):
        self.n_features_in_ = np.asarray(X).shape[1]
        return self

    def transform(self, X):
        X = np.array(X, dtype=float, copy=True)
        cols = list(self.columns)
        if cols:
            X[:, cols] = np.log10(np.maximum(X[:, cols], self.floor))
        return X


def make_model(name: str, feature_names: list[str], params: ClassifyParams = ClassifyParams(),
               n_jobs: int = 1) -> Pipeline:
    """The sklearn pipeline of one model: log of scale features → standardise → classifier.

    ``n_jobs``: threads that grow the random forest's trees (the trees do not depend on it)."""
    log_cols = tuple(i for i, c in enumerate(feature_names) if c in SCALE_FEATURES) if params.log_scale_features else ()
    steps = [("log", LogScale(log_cols)), ("scale", StandardScaler())]
    gb = GaussianBayes(params.shrinkage, params.shrinkage_target, params.var_floor, "equal")
    if name == "gauss_bayes":
        steps.append(("clf", gb))
    elif name == "lda_gauss_bayes":
        steps.append(("lda", LinearDiscriminantAnalysis(solver="eigen", shrinkage="auto")))
        steps.append(("clf", gb))
    elif name == "lda":
        steps.append(("clf", LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")))
    elif name == "random_forest":
        steps.append(("clf", RandomForestClassifier(n_estimators=params.n_trees, random_state=params.seed,
                                                    class_weight="balanced", min_samples_leaf=2,
                                                    n_jobs=max(1, n_jobs))))
    else:
        raise ValueError(f"unknown model {name!r}; expected one of {MODELS}")
    return Pipeline(steps)


def _fit(name, feature_names, params, Xtr, ytr, n_jobs: int = 1):
    """The model fitted on (Xtr, ytr), or the one class when (Xtr, ytr) has only one."""
    classes = np.unique(ytr)
    if classes.size < 2:
        return classes[:1]
    model = make_model(name, feature_names, params, n_jobs=n_jobs)
    if name == "lda":
        # equal priors for the LDA baseline too, so all models answer the same question
        model.set_params(clf__priors=np.full(classes.size, 1.0 / classes.size))
    # The forest's threads each save, reset and restore the process-wide warning filters
    # (sklearn.utils.parallel), and that is not thread-safe: a fit could leave them empty, and every
    # later fit and prediction then warned once per tree ("`sklearn.utils.parallel.delayed` should
    # be used with ...", 6054 lines on stderr in one 8-recording bench run). The filters as they
    # were before the fit are put back after it.
    with warnings.catch_warnings():
        model.fit(Xtr, ytr)
    if name == "random_forest":
        # one thread to predict: threads would add the trees' votes in a varying order
        model.set_params(clf__n_jobs=1)
    return model


def _predict(model, Xte) -> tuple[np.ndarray, np.ndarray]:
    """Predicted labels and maximum posteriors of a model of :func:`_fit` for Xte."""
    if isinstance(model, np.ndarray):  # one class
        return np.repeat(model, len(Xte)).astype(object), np.ones(len(Xte))
    proba = model.predict_proba(Xte)
    k = np.argmax(proba, axis=1)
    return model.classes_[k].astype(object), proba[np.arange(len(Xte)), k]


#: Consecutive outside windows that make a sustained stretch of motion unlike every trained class.
#: A window is a mixture of at most two modes, and a bout shorter than a window makes at most two
#: consecutive mixtures (A|B, B|C), so shorter runs are taken for transitions and keep their mode.
SUSTAINED_OUTSIDE_WINDOWS = 3


def sustained_outside(outside: np.ndarray, recording_ids: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Which outside windows lie in a run of at least SUSTAINED_OUTSIDE_WINDOWS consecutive outside
    windows of their recording (ordered by start, s), or in a recording that is outside throughout."""
    outside = np.asarray(outside, dtype=bool)
    out = np.zeros(outside.size, dtype=bool)
    rec = np.asarray(recording_ids).astype(str)
    for r in np.unique(rec):
        idx = np.flatnonzero(rec == r)
        idx = idx[np.argsort(np.asarray(starts, dtype=float)[idx], kind="stable")]
        flags = outside[idx]
        if flags.all():
            out[idx] = True
            continue
        for k, e in true_runs(flags):
            if e - k >= SUSTAINED_OUTSIDE_WINDOWS:
                out[idx[k:e]] = True
    return out


def _held_out_distances(X: np.ndarray, y: np.ndarray, groups: np.ndarray, feature_names: list[str],
                        params: ClassifyParams, classes: np.ndarray) -> list[np.ndarray]:
    """Per class, the squared Mahalanobis distances of its training windows to their own class model
    fitted without their recording (group); in-sample for a class with one recording only."""
    out: list[list[np.ndarray]] = [[] for _ in classes]
    seen = [False] * len(classes)
    for g in np.unique(groups):
        te = groups == g
        tr_labels = np.unique(y[~te])
        if tr_labels.size < 2:
            continue
        model = make_model("gauss_bayes", feature_names, params).fit(X[~te], y[~te])
        d2 = model[-1].class_mahalanobis(model[:-1].transform(X[te]))
        for j, c in enumerate(classes):
            mine = y[te] == c
            k = np.searchsorted(model[-1].classes_, c)
            if mine.any() and k < len(model[-1].classes_) and model[-1].classes_[k] == c:
                out[j].append(d2[mine, k])
                seen[j] = True
    return [np.concatenate(v) if seen[j] else np.zeros(0) for j, v in enumerate(out)]


def outside_trained_classes(X: np.ndarray, y: np.ndarray, Xu: np.ndarray, feature_names: list[str],
                            params: ClassifyParams = ClassifyParams(),
                            groups: np.ndarray | None = None, limits: np.ndarray | None = None) -> np.ndarray:
    """Which windows of ``Xu`` resemble none of the classes trained on (X, y): a boolean per row.

    The classifier of eq. 21–22 always returns one of the trained classes, with a posterior near 1
    for a window far from all of them (the least unlikely class wins), so the posterior cannot
    reveal a mode nobody labelled. This test uses the class models of eq. 20 themselves, fitted
    as the ``gauss_bayes`` pipeline fits them (log-scaled, standardised features, shrunk
    covariances): a window is outside when, for every class j, its squared Mahalanobis distance
    d²_j exceeds the threshold of that class, the larger of the ``novelty_level`` quantile of
    χ² with as many degrees of freedom as features (d² of a window of the class, were the model
    exact) and the same quantile of d²_j over class j's training windows, each measured with the
    class model fitted without the window's own recording (``groups``; a new recording of a
    trained class is farther from the model than the windows it was fitted on, and real features
    are heavier-tailed than normal). Without ``groups``, or for a class with one recording, the
    in-sample distances are used. ``novelty_level = 1`` returns all False.

    Parameters
    ----------
    X, y : labelled training windows (n, q) and their labels (at least two classes).
    Xu : windows to test (m, q), finite.
    feature_names : names of the q columns (which are scale features, log-scaled).
    groups : (n,) recording of each training window.
    limits : the classes' limits of :func:`novelty_limits` for (X, y, groups), if known.
    """
    Xu = np.asarray(Xu, dtype=float)
    y = np.asarray(y)
    if params.novelty_level >= 1.0 or len(Xu) == 0:
        return np.zeros(len(Xu), dtype=bool)
    model = make_model("gauss_bayes", feature_names, params).fit(X, y)
    if limits is None:
        limits = novelty_limits(X, y, feature_names, params, groups, model=model)
    d2 = model[-1].class_mahalanobis(model[:-1].transform(Xu))
    return np.all(d2 > np.asarray(limits, dtype=float)[None, :], axis=1)


def novelty_limits(X: np.ndarray, y: np.ndarray, feature_names: list[str], params: ClassifyParams = ClassifyParams(),
                   groups: np.ndarray | None = None, model: Pipeline | None = None) -> np.ndarray:
    """The squared-Mahalanobis limit of each trained class (sorted labels) beyond which a window is
    outside it (:func:`outside_trained_classes`): the larger of the ``novelty_level`` quantile of
    χ² with as many degrees of freedom as features and that quantile of the class's own training
    windows' d², each held out by recording (``groups``; in-sample without them or for a class of
    one recording). Depends on the labelled windows alone. ``model``: the ``gauss_bayes``
    pipeline already fitted on (X, y), if the caller has it. Dimensionless (d² of standardised
    features), shape (r,).
    """
    from scipy.stats import chi2

    X = np.asarray(X, dtype=float)
    y = np.asarray(y)
    if model is None:
        model = make_model("gauss_bayes", feature_names, params).fit(X, y)
    transform, gb = model[:-1], model[-1]
    d2_train = gb.class_mahalanobis(transform.transform(X))
    own = np.searchsorted(gb.classes_, y)
    held = (_held_out_distances(X, y, np.asarray(groups), feature_names, params, gb.classes_)
            if groups is not None else [np.zeros(0)] * len(gb.classes_))
    q = X.shape[1]
    return np.array([max(float(chi2.ppf(params.novelty_level, q)),
                         float(np.quantile(held[j] if held[j].size else d2_train[own == j, j],
                                           params.novelty_level)))
                     for j in range(len(gb.classes_))])


def lda_projection(X: np.ndarray, y: np.ndarray, feature_names: list[str], params: ClassifyParams = ClassifyParams(),
                   X_all: np.ndarray | None = None) -> np.ndarray:
    """Project features onto the (up to) two best linear discriminant directions (Fig. 12).

    Parameters
    ----------
    X : (n, q) labelled features (columns ``feature_names``), y : (n,) labels.
    X_all : optional (m, q) features to project (default X).

    Returns
    -------
    (m, k) projections, k = min(2, r − 1) columns (dimensionless discriminant units).
    """
    log_cols = tuple(i for i, c in enumerate(feature_names) if c in SCALE_FEATURES) if params.log_scale_features else ()
    r = np.unique(y).size
    if r < 2:
        raise ValueError("the LDA projection needs at least two classes")
    k = min(2, r - 1)
    pipe = Pipeline([("log", LogScale(log_cols)), ("scale", StandardScaler()),
                     ("lda", LinearDiscriminantAnalysis(solver="eigen", shrinkage="auto", n_components=k))])
    pipe.fit(X, y)
    return pipe.transform(X if X_all is None else X_all)


def lda_projection_frame(features: pd.DataFrame, params: ClassifyParams = ClassifyParams()) -> pd.DataFrame:
    """The Fig. 12 projection of every window with finite features, fitted on the labelled ones.

    Returns recording_id, window_start_s [s], label, ld1, ld2 (dimensionless discriminant units;
    ld2 NaN with two classes); empty when fewer than two classes are labelled.
    """
    cols = select_features(features, params)
    empty = pd.DataFrame({"recording_id": pd.Series(dtype=str), "window_start_s": pd.Series(dtype=float),
                          "label": pd.Series(dtype=str), "ld1": pd.Series(dtype=float), "ld2": pd.Series(dtype=float)})
    if not cols:
        return empty
    ok = np.all(np.isfinite(features[cols].to_numpy(float)), axis=1)
    lab = features[ok & features["label"].notna().to_numpy()]
    if lab["label"].nunique() < 2:
        return empty
    z = lda_projection(lab[cols].to_numpy(float), lab["label"].astype(str).to_numpy(), cols, params,
                       X_all=features.loc[ok, cols].to_numpy(float))
    out = features.loc[ok, ["recording_id", "window_start_s", "label"]].reset_index(drop=True)
    out["ld1"] = z[:, 0]
    out["ld2"] = z[:, 1] if z.shape[1] > 1 else np.nan
    return out


def select_features(features: pd.DataFrame, params: ClassifyParams = ClassifyParams()) -> list[str]:
    """Feature columns used: ``params.features`` or every known feature finite in all labelled windows."""
    lab = features[features["label"].notna()]
    if params.features:
        missing = [c for c in params.features if c not in features.columns]
        if missing:
            raise ValueError(f"features not in the window table: {missing}")
        return list(params.features)
    cols = [c for c in FEATURES if c in features.columns and len(lab) and np.all(np.isfinite(lab[c].to_numpy(float)))]
    return cols


def _folds(scheme: str, lab: pd.DataFrame, params: ClassifyParams):
    """Yield (fold id, train index, test index) over the labelled windows for a scheme."""
    y = lab["label"].to_numpy(object).astype(str)
    idx = np.arange(len(lab))
    if scheme == "in_sample":
        yield 0, idx, idx
    elif scheme == "loso":
        subj = lab["subject"]
        ok = subj.notna().to_numpy()
        groups = subj[ok].astype(str).to_numpy()
        if np.unique(groups).size < 2:
            return
        for f, (tr, te) in enumerate(LeaveOneGroupOut().split(idx[ok], y[ok], groups)):
            yield f, idx[ok][tr], idx[ok][te]
    elif scheme == "holdout":
        split = lab["split"].astype(str).str.lower().to_numpy() if "split" in lab else np.array([])
        tr, te = idx[split == "train"], idx[split == "test"]
        if tr.size and te.size:
            yield 0, tr, te
    elif scheme == "recording_cv":
        groups = lab["recording_id"].astype(str).to_numpy()
        n_rec = np.unique(groups).size
        if n_rec < 2:
            return
        cv = StratifiedGroupKFold(n_splits=min(params.n_folds, n_rec), shuffle=True, random_state=params.seed)
        for f, (tr, te) in enumerate(_quiet_split(cv, idx, y, groups)):
            yield f, tr, te
    elif scheme == "per_subject":
        if "subject" not in lab:
            return
        f = 0
        for _, sub in lab.groupby(lab["subject"].astype(str), sort=True):
            if sub["subject"].isna().all():
                continue
            pos = idx[lab.index.get_indexer(sub.index)]
            groups = sub["recording_id"].astype(str).to_numpy()
            n_rec = np.unique(groups).size
            if n_rec < 2:
                continue
            ys = y[pos]
            if np.unique(ys).size < 2:
                continue  # one class: every prediction would be right by construction
            k = min(params.n_folds, n_rec)
            cv = StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=params.seed)
            for tr, te in _quiet_split(cv, pos, ys, groups):
                yield f, pos[tr], pos[te]
                f += 1


def _quiet_split(cv, X, y, groups) -> list:
    """The folds of ``cv``, without scikit-learn's warning that a class has fewer recordings than
    folds (stratification is then best effort; every fold is still a valid grouped split)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The least populated class in y has only")
        return list(cv.split(X, y, groups))


def _metrics(true: np.ndarray, pred: np.ndarray) -> tuple[float, float]:
    """Accuracy and balanced accuracy (the mean over the true classes of each class's recall)."""
    if true.size == 0:
        return float("nan"), float("nan")
    hit = true == pred
    recalls = [hit[true == c].mean() for c in np.unique(true)]
    return float(hit.mean()), float(np.mean(recalls))


def reject_table(pred: pd.DataFrame, thresholds) -> pd.DataFrame:
    """Coverage and accuracy on accepted windows over reject thresholds (partial classification, 4.3).

    ``pred`` has model, scheme, true_label, predicted_label, posterior. A window is accepted when
    its maximum posterior ≥ threshold. Coverage (fraction accepted) never increases with the
    threshold.
    """
    rows = []
    for (model, scheme), g in pred.groupby(["model", "scheme"], sort=True):
        t = g["true_label"].to_numpy(object).astype(str)
        p = g["predicted_label"].to_numpy(object).astype(str)
        post = g["posterior"].to_numpy(float)
        for th in thresholds:
            acc_m = post >= th
            a, b = _metrics(t[acc_m], p[acc_m])
            rows.append({"model": model, "scheme": scheme, "threshold": float(th),
                         "coverage": float(acc_m.mean()) if acc_m.size else float("nan"),
                         "n_accepted": int(acc_m.sum()), "accuracy_accepted": a,
                         "balanced_accuracy_accepted": b})
    cols = ["model", "scheme", "threshold", "coverage", "n_accepted", "accuracy_accepted", "balanced_accuracy_accepted"]
    return pd.DataFrame(rows, columns=cols)


#: One fit of the evaluation: (model, training rows, [test rows, ...]), rows of the fit's matrix.
FitItem = tuple[str, np.ndarray, list[np.ndarray]]

#: Relative cost of one training window for a model (a random forest of 200 trees against a
#: covariance): what the fits are balanced on when they are spread over processes.
_FIT_COST = {"random_forest": 100.0}


class FitFailure:
    """A model that could not be fitted on a fold's training windows (``reason``: the error)."""

    def __init__(self, reason: str):
        self.reason = reason


def fit_predict(Z: np.ndarray, y: np.ndarray, feature_names: list[str], params: ClassifyParams,
                items: list[FitItem], n_jobs: int = 1) -> list:
    """For each item (model, train, tests): the model fitted on the rows ``Z[train]`` with labels
    ``y[train]``, and its predicted labels and maximum posteriors (0–1) for each ``Z[test]`` — or a
    :class:`FitFailure` when the fit fails (a linear algebra error on a few, nearly identical
    windows of a class: a small first folder of one's own). ``Z``: (n, q) features, its first
    ``len(y)`` rows labelled; what a pool worker runs."""
    out: list = []
    for model, tr, tests in items:
        try:
            fitted = _fit(model, feature_names, params, Z[tr], y[tr], n_jobs)
            out.append([_predict(fitted, Z[te]) for te in tests])
        except (np.linalg.LinAlgError, ValueError) as exc:
            out.append(FitFailure(f"{type(exc).__name__}: {' '.join(str(exc).split())}"))
    return out


def _start_fits(Z: np.ndarray, y: np.ndarray, feature_names: list[str], params: ClassifyParams,
                items: list[FitItem], n_jobs: int, pool) -> Callable[[], list]:
    """Start the fits of ``items``; returns the function that waits for their results (in item order).

    With a process ``pool`` (concurrent.futures; its workers, ``n_jobs`` of them, grow one tree at a
    time) the fits are dealt out costliest first into a few batches per worker, each batch one task
    (it carries ``Z`` once); meanwhile this process is free. Without, they run here when collected,
    the forest with ``n_jobs`` threads. A fit's result depends on neither (fixed seeds, one thread to
    predict). A pool whose worker died: the fits are run here."""
    if pool is None or len(items) < 2:
        return lambda: fit_predict(Z, y, feature_names, params, items, n_jobs)
    from concurrent.futures.process import BrokenProcessPool

    cost = [len(tr) * _FIT_COST.get(model, 1.0) + sum(len(te) for te in tests) for model, tr, tests in items]
    n_batches = min(len(items), 3 * max(1, n_jobs))
    batches: list[list[int]] = [[] for _ in range(n_batches)]
    load = [0.0] * n_batches
    for i in sorted(range(len(items)), key=lambda i: -cost[i]):  # longest first, into the lightest batch
        b = int(np.argmin(load))
        batches[b].append(i)
        load[b] += cost[i]
    order = sorted((b for b in range(n_batches) if batches[b]), key=lambda b: -load[b])
    futures = [(batches[b], pool.submit(fit_predict, Z, y, feature_names, params, [items[i] for i in batches[b]]))
               for b in order]

    def collect() -> list:
        out: list = [None] * len(items)
        try:
            for idx, fut in futures:
                for i, res in zip(idx, fut.result(), strict=True):
                    out[i] = res
        except BrokenProcessPool:
            import logging

            logging.getLogger("pdr-batch").warning("a classifier worker died; fitting the models in this process")
            return fit_predict(Z, y, feature_names, params, items, n_jobs)
        return out

    return collect


def evaluate(features: pd.DataFrame, params: ClassifyParams = ClassifyParams(), n_jobs: int = 1,
             pool=None, cv: dict[str, pd.DataFrame] | None = None) -> dict[str, pd.DataFrame]:
    """Evaluate every model under every applicable scheme and predict the unlabelled windows.

    Parameters
    ----------
    features : one row per window with recording_id, subject (may be null), split (may be null or
        absent), window_start_s, window_end_s (s), label (null = unlabelled or straddling) and
        feature columns (see :mod:`pipeline.signal.features`).
    params : classifier parameters.
    n_jobs : threads that grow a random forest, or with ``pool`` its workers (the results depend on
        neither).
    pool : a process pool (concurrent.futures) to spread the fits over, or None.
    cv : the cross-validation of these labelled windows with these ``params``, as an earlier call
        returned it (:data:`CV_TABLES`): only the unlabelled windows are predicted.

    Returns
    -------
    dict with
    ``window_predictions`` — recording_id, window_start_s, window_end_s, model, scheme, fold,
    true_label (null for ``applied``), predicted_label, posterior (maximum posterior, 0–1),
    rejected (posterior < reject_threshold, or in a sustained stretch outside the trained classes), outside_classes
    (``applied`` rows: the window resembles none of the trained classes,
    :func:`outside_trained_classes`; null for the other schemes); out-of-sample schemes give each window the
    prediction of the fold in which it was tested.
    ``classifier_evaluation`` — model, scheme, accuracy, balanced_accuracy (all windows, no
    rejection), coverage, reject_threshold, accuracy_accepted, balanced_accuracy_accepted,
    n_windows, n_recordings, n_folds, features.
    ``reject_curve`` — model, scheme, threshold, coverage, n_accepted, accuracy_accepted,
    balanced_accuracy_accepted.
    ``novelty_limits`` (when unlabelled windows were tested) — label, limit: the classes'
    :func:`novelty_limits` (d², dimensionless).
    The labelled windows alone decide every table but the ``applied`` rows (:func:`cv_part`).
    """
    need = {"recording_id", "window_start_s", "window_end_s", "label"}
    missing = need - set(features.columns)
    if missing:
        raise ValueError(f"features lacks columns {sorted(missing)}")
    df = features.reset_index(drop=True).copy()
    if "subject" not in df:
        df["subject"] = None
    if "split" not in df:
        df["split"] = None
    cols = select_features(df, params)
    lab = df[df["label"].notna()].reset_index(drop=True)
    if not cols or lab["label"].nunique() < 2:
        empty = pd.DataFrame(columns=PRED_COLS)
        return {"window_predictions": empty, "classifier_evaluation": pd.DataFrame(columns=EVAL_COLS),
                "reject_curve": reject_table(empty, params.reject_grid)}
    X = lab[cols].to_numpy(float)
    y = lab["label"].astype(str).to_numpy()
    unl = df[df["label"].isna()].reset_index(drop=True)
    Xu = unl[cols].to_numpy(float)
    ok = np.all(np.isfinite(Xu), axis=1) if len(unl) else np.zeros(0, dtype=bool)
    Z = np.vstack([X, Xu[ok]]) if ok.any() else X
    unlabelled = np.arange(len(X), len(Z))  # rows of Z: the finite unlabelled windows
    items: list[FitItem] = []
    plan = []  # (scheme, model, folds, item of each fold)
    applied_from: dict[str, tuple[int, int]] = {}  # model -> (item, test) predicting the unlabelled windows
    if cv is None:
        for scheme in params.schemes:
            folds = list(_folds(scheme, lab, params))
            if not folds:
                continue
            for model in params.models:
                ids = []
                for _, tr, te in folds:
                    tests = [te]
                    if scheme == "in_sample" and ok.any() and model not in applied_from:
                        # trained on every labelled window, as `applied` is: one fit for both
                        applied_from[model] = (len(items), 1)
                        tests.append(unlabelled)
                    ids.append(len(items))
                    items.append((model, tr, tests))
                plan.append((scheme, model, folds, ids))
    if ok.any():
        for model in params.models:
            if model not in applied_from:
                applied_from[model] = (len(items), 0)
                items.append((model, np.arange(len(X)), [unlabelled]))
    collect = _start_fits(Z, y, cols, params, items, n_jobs, pool)
    # meanwhile (the fits may be in other processes): which unlabelled windows no class explains
    outside = np.zeros(len(unl), dtype=bool)
    limits = None
    if ok.any() and params.novelty_level < 1.0:
        groups = lab["recording_id"].astype(str).to_numpy()
        known = (cv or {}).get("novelty_limits")
        if known is not None and len(known):
            limits = known.sort_values("label")["limit"].to_numpy(float)
        else:
            limits = novelty_limits(X, y, cols, params, groups)
        outside[ok] = outside_trained_classes(X, y, Xu[ok], cols, params, groups=groups, limits=limits)
    results = collect()
    if cv is None:
        out_pred: list[pd.DataFrame] = []
        evals = []
        for scheme, model, folds, ids in plan:
            failed = next((results[i] for i in ids if isinstance(results[i], FitFailure)), None)
            if failed is not None:
                why = (f"{model} could not be fitted on the training windows of a fold ({failed.reason}): too few or "
                       "too similar windows of a class; label more, or leave the model out ([classify] models)")
                logging.getLogger("pdr-batch").warning("classifier: %s (%s)", why, scheme)
                evals.append({"model": model, "scheme": scheme, "reject_threshold": params.reject_threshold,
                              "n_windows": int(len(lab)), "n_recordings": int(lab["recording_id"].nunique()),
                              "n_folds": int(len(folds)), "features": ",".join(cols), "reason": why})
                continue
            parts = []
            for (f, _, te), i in zip(folds, ids, strict=True):
                p, post = results[i][0]
                parts.append(pd.DataFrame({"i": te, "fold": f, "predicted_label": p, "posterior": post}))
            pr = pd.concat(parts, ignore_index=True)
            w = lab.loc[pr["i"], ["recording_id", "window_start_s", "window_end_s"]].reset_index(drop=True)
            w["model"], w["scheme"], w["fold"] = model, scheme, pr["fold"].to_numpy()
            w["true_label"] = y[pr["i"].to_numpy()]
            w["predicted_label"] = pr["predicted_label"].to_numpy()
            w["posterior"] = pr["posterior"].to_numpy(float)
            w["rejected"] = w["posterior"] < params.reject_threshold
            w["outside_classes"] = pd.array([pd.NA] * len(w), dtype="boolean")
            out_pred.append(w[PRED_COLS])
            t, p = w["true_label"].to_numpy(str), w["predicted_label"].to_numpy(str)
            acc, bal = _metrics(t, p)
            keep = ~w["rejected"].to_numpy()
            acc_a, bal_a = _metrics(t[keep], p[keep])
            evals.append({"model": model, "scheme": scheme, "accuracy": acc, "balanced_accuracy": bal,
                          "coverage": float(keep.mean()), "reject_threshold": params.reject_threshold,
                          "accuracy_accepted": acc_a, "balanced_accuracy_accepted": bal_a,
                          "n_windows": int(len(w)), "n_recordings": int(w["recording_id"].nunique()),
                          "n_folds": int(len(folds)), "features": ",".join(cols), "reason": None})
        pred = pd.concat(out_pred, ignore_index=True) if out_pred else pd.DataFrame(columns=PRED_COLS)
        evaluation = pd.DataFrame(evals, columns=EVAL_COLS)
        curve = reject_table(pred, params.reject_grid)
    else:
        pred, evaluation, curve = cv["window_predictions"], cv["classifier_evaluation"], cv["reject_curve"]
    # applied: every labelled window trains, unlabelled windows are predicted
    if len(unl):
        sustained = sustained_outside(outside, unl["recording_id"].to_numpy(), unl["window_start_s"].to_numpy())
        for model in params.models:
            w = unl[["recording_id", "window_start_s", "window_end_s"]].copy()
            w["model"], w["scheme"], w["fold"], w["true_label"] = model, "applied", 0, None
            p = np.full(len(unl), None, dtype=object)
            post = np.full(len(unl), np.nan)
            if ok.any() and not isinstance(results[applied_from[model][0]], FitFailure):  # else unclassified
                i, k = applied_from[model]
                p[ok], post[ok] = results[i][k]
            w["predicted_label"], w["posterior"] = p, post
            w["rejected"] = ~(post >= params.reject_threshold) | sustained
            w["outside_classes"] = pd.array(outside, dtype="boolean")
            pred = pd.concat([pred, w[PRED_COLS]], ignore_index=True)
    out = {"window_predictions": pred, "classifier_evaluation": evaluation, "reject_curve": curve}
    if limits is not None:
        out["novelty_limits"] = pd.DataFrame({"label": np.unique(y), "limit": limits})
    return out


#: The tables of :func:`evaluate` that the labelled windows alone decide (the ``applied`` rows of
#: window_predictions left out): what a run keeps to skip the cross-validation of an unchanged
#: labelled set.
CV_TABLES = ("window_predictions", "classifier_evaluation", "reject_curve", "novelty_limits")


def cv_part(results: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """The :data:`CV_TABLES` of an :func:`evaluate` result, for its ``cv`` argument."""
    out = {k: v for k, v in results.items() if k in CV_TABLES}
    wp = out["window_predictions"]
    out["window_predictions"] = wp[wp["scheme"] != "applied"].reset_index(drop=True)
    return out


PRED_COLS = ["recording_id", "window_start_s", "window_end_s", "model", "scheme", "fold", "true_label",
             "predicted_label", "posterior", "rejected", "outside_classes"]
EVAL_COLS = ["model", "scheme", "accuracy", "balanced_accuracy", "coverage", "reject_threshold",
             "accuracy_accepted", "balanced_accuracy_accepted", "n_windows", "n_recordings", "n_folds", "features",
             "reason"]
