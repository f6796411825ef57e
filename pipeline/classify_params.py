"""Parameters of the classification stage (``[classify]``), apart from :mod:`pipeline.classify` so
that reading the configuration does not import scikit-learn."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODELS = ("gauss_bayes", "lda_gauss_bayes", "lda", "random_forest")
SCHEMES = ("loso", "holdout", "recording_cv", "per_subject", "in_sample")


@dataclass(frozen=True)
class ClassifyParams:
    """Classifier and evaluation parameters (chapter 4.1–4.3).

    Attributes
    ----------
    models : models to fit: ``gauss_bayes`` (the chapter's, eq. 20–22, all features),
        ``lda_gauss_bayes`` (features compressed to the r − 1 best linear discriminant
        directions, then the chapter's classifier: 4.2's "compress via linear transformations"),
        ``lda`` (scikit-learn LinearDiscriminantAnalysis, equal priors), ``random_forest``.
    schemes : evaluation schemes to run when the data allow them (see module docstring).
    features : feature columns to use; empty = every known feature (``FEATURES``) that is
        finite in every labelled window.
    log_scale_features : take log10 of positive scale features before standardising.
    shrinkage : λ in [0, 1], shrinkage of each class covariance towards ``shrinkage_target``.
        0.1 keeps a 16-feature class model invertible with ~10 training windows per class.
    shrinkage_target : ``pooled`` (pooled within-class covariance) or ``diag``.
    var_floor : added to the covariance diagonal, in standardised units (variance of 1).
    reject_threshold : default reject threshold on the maximum posterior (4.3), in [0, 1].
    reject_grid : thresholds of the coverage-vs-accuracy table.
    n_folds : folds of the recording-grouped k-fold (``recording_cv``, ``per_subject``).
    n_trees : trees of the random forest.
    seed : seed of every random generator (folds, random forest).
    applied_model : the model whose ``applied`` predictions decide the motion mode of unlabelled
        recordings (table ``motion_intervals``); empty = the first of ``models``.
    pdr_modes : motion modes that enable PDR (4.4): in a recording without labels only the steps
        inside intervals classified as one of these feed step counts, step-length models,
        distances and tracks (table ``pdr_steps``).
    still_modes : motion modes without locomotion: the steps that continue a PDR interval's
        rhythm into an interval of one of these (or into rejected windows) and stop within a
        window are kept for PDR (table ``walk_edges``); into any other mode they are not.
    merge_gap_s : accepted windows of one mode closer than this (s) form one interval.
    novelty_level : an unlabelled window is outside the trained classes when, for every class,
        its squared Mahalanobis distance (eq. 20's exponent, log-scaled standardised features)
        exceeds both this quantile of the chi-squared distribution with as many degrees of freedom
        as features and this quantile of the class's training windows' distances, each to the
        class model fitted without the window's recording; such windows are rejected (no mode)
        where SUSTAINED_OUTSIDE_WINDOWS of them follow each other or they fill the recording. In (0, 1]; 1 switches the test off.
    """

    models: tuple[str, ...] = MODELS
    schemes: tuple[str, ...] = SCHEMES
    features: tuple[str, ...] = ()
    log_scale_features: bool = True
    shrinkage: float = 0.1
    shrinkage_target: str = "pooled"
    var_floor: float = 1e-3
    reject_threshold: float = 0.9
    reject_grid: tuple[float, ...] = (0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.999)
    n_folds: int = 5
    n_trees: int = 200
    seed: int = 0
    applied_model: str = ""
    pdr_modes: tuple[str, ...] = ("walking",)
    still_modes: tuple[str, ...] = ("stationary",)
    merge_gap_s: float = 0.5
    novelty_level: float = 0.999

    def __post_init__(self) -> None:
        bad = [m for m in self.models if m not in MODELS]
        if bad or not self.models:
            raise ValueError(f"models must be a non-empty subset of {MODELS}, got {self.models!r}")
        bad = [s for s in self.schemes if s not in SCHEMES]
        if bad:
            raise ValueError(f"schemes must be a subset of {SCHEMES}, got {self.schemes!r}")
        if not (0.0 <= self.shrinkage <= 1.0):
            raise ValueError(f"shrinkage must be in [0, 1], got {self.shrinkage!r}")
        if self.shrinkage_target not in ("pooled", "diag"):
            raise ValueError(f"shrinkage_target must be 'pooled' or 'diag', got {self.shrinkage_target!r}")
        if not (self.var_floor >= 0):
            raise ValueError(f"var_floor must be >= 0, got {self.var_floor!r}")
        if not (0.0 <= self.reject_threshold <= 1.0):
            raise ValueError(f"reject_threshold must be in [0, 1], got {self.reject_threshold!r}")
        if any(not (0.0 <= t <= 1.0) for t in self.reject_grid):
            raise ValueError(f"reject_grid thresholds must be in [0, 1], got {self.reject_grid!r}")
        if not (isinstance(self.n_folds, (int, np.integer)) and self.n_folds >= 2):
            raise ValueError(f"n_folds must be an integer >= 2, got {self.n_folds!r}")
        if not (isinstance(self.n_trees, (int, np.integer)) and self.n_trees >= 1):
            raise ValueError(f"n_trees must be a positive integer, got {self.n_trees!r}")
        if self.applied_model and self.applied_model not in self.models:
            raise ValueError(f"applied_model must be one of models {self.models!r}, got {self.applied_model!r}")
        overlap = set(self.still_modes) & set(self.pdr_modes)
        if overlap:
            raise ValueError(f"still_modes and pdr_modes share {sorted(overlap)!r}: a mode either enables PDR or is still")
        if not (self.merge_gap_s >= 0):
            raise ValueError(f"merge_gap_s must be >= 0 s, got {self.merge_gap_s!r}")
        if not (0.0 < self.novelty_level <= 1.0):
            raise ValueError(f"novelty_level must be in (0, 1], got {self.novelty_level!r}")

    @property
    def mode_model(self) -> str:
        """The model that labels unlabelled recordings (``applied_model`` or the first model)."""
        return self.applied_model or self.models[0]
