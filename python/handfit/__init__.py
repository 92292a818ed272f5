"""handfit: hand pose and shape estimation with a constrained EKF (Shimada et al.).

The native core (Rust, ``handfit._handfit``) provides the hand model, constraints,
exact truncated-normal moments, Gaussian truncation, the constrained multiple-hypothesis
EKF tracker, a synthetic-sequence simulator and the silhouette pipeline
(``load_silhouette``, ``extract_features``, ``render_silhouette``, ``observe``,
``track_pngs``). Every call that does real work releases
the GIL, so trackers in different threads run in parallel: ``track_many`` tracks many
sequence folders on a thread pool (``handfit.batch``).

Units: pixels for lengths, radians for angles, frames for time. Arrays are float64
numpy arrays in and out (any array-like is accepted); NaN marks a missing observation
entry.

Example:
    >>> import numpy as np, handfit
    >>> model = handfit.HandModel.two_finger()
    >>> model.state_dim
    37
    >>> handfit.truncnorm_moments(0.0, np.inf)[0]  # doctest: +ELLIPSIS
    0.79788456...

``handfit.plot`` (needs matplotlib, the ``plot`` extra) draws estimates over frames.
"""

from ._handfit import (
    MAX_FINGERS,
    MAX_IMAGE_HEIGHT,
    MAX_IMAGE_WIDTH,
    ActedConstraint,
    Candidate,
    Constraints,
    Estimate,
    Features,
    FixedLagSmoother,
    HandfitError,
    HandfitIOError,
    HandfitValueError,
    HandModel,
    Hypothesis,
    NumericalError,
    Observation,
    ObsNoise,
    ProcessNoise,
    Protrusion,
    RoughPrior,
    Simulator,
    StepDiagnostics,
    Tracker,
    UnknownNameError,
    __version__,
    entry_labels,
    extract_features,
    jacobian,
    load_silhouette,
    log_normal_mass,
    observe,
    observed_entries,
    paper_hand_shape,
    predict_entries,
    project,
    render_silhouette,
    track_pngs,
    truncate_gaussian,
    truncnorm_moments,
)
from .batch import FolderResult, sequence_frames, track_many

__all__ = [
    "MAX_FINGERS",
    "MAX_IMAGE_HEIGHT",
    "MAX_IMAGE_WIDTH",
    "ActedConstraint",
    "Candidate",
    "Constraints",
    "Estimate",
    "Features",
    "FixedLagSmoother",
    "FolderResult",
    "HandModel",
    "HandfitError",
    "HandfitIOError",
    "HandfitValueError",
    "Hypothesis",
    "NumericalError",
    "ObsNoise",
    "Observation",
    "ProcessNoise",
    "Protrusion",
    "RoughPrior",
    "Simulator",
    "StepDiagnostics",
    "Tracker",
    "UnknownNameError",
    "__version__",
    "entry_labels",
    "extract_features",
    "jacobian",
    "load_silhouette",
    "log_normal_mass",
    "observe",
    "observed_entries",
    "paper_hand_shape",
    "predict_entries",
    "project",
    "render_silhouette",
    "sequence_frames",
    "track_many",
    "track_pngs",
    "truncate_gaussian",
    "truncnorm_moments",
]
