"""Attractor: stable motion policies learned from demonstrations.

A physically-consistent Bayesian non-parametric GMM (PC-GMM) and a globally asymptotically
stable LPV dynamical system x_dot = sum_k gamma_k(x) A_k (x - x*) (Figueroa & Billard, CoRL
2018), learned from numpy arrays or CSV files, updated incrementally, evaluated in C++, and the
Attractor daemon reached over DDS. Everything here is the C++ library (attractor._attractor)
bound with pybind11; this file only gathers it.

    import attractor
    demos = attractor.load_demonstrations("CShape.csv")
    model = attractor.fit(demos)              # PC-GMM + O3 (P-QLF) through Ipopt
    xdot = model.evaluate(points)             # (N, M) -> (N, M)
    attractor.plot(model, demos, path="cshape.png")

Errors derive from attractor.Error; bad arguments raise attractor.InvalidArgument, a
ValueError whose message names the argument, the value and the rule (as attractorctl says it).
"""

from ._attractor import (  # noqa: F401  (the package's interface)
    AdminError,
    BatchRejected,
    Client,
    Clustering,
    CredentialError,
    DataError,
    DdsError,
    Demonstrations,
    Error,
    FailedPrecondition,
    FitError,
    InvalidArgument,
    Learner,
    Model,
    NoAnswerError,
    NotFound,
    PermissionDenied,
    Subscription,
    UnstableModelError,
    __version__,
    cluster,
    fit,
    load_demonstrations,
    load_learner,
    load_model,
    set_log_level,
)
from ._plot import plot  # noqa: F401

__all__ = [
    "AdminError",
    "BatchRejected",
    "Client",
    "Clustering",
    "CredentialError",
    "DataError",
    "DdsError",
    "Demonstrations",
    "Error",
    "FailedPrecondition",
    "FitError",
    "InvalidArgument",
    "Learner",
    "Model",
    "NoAnswerError",
    "NotFound",
    "PermissionDenied",
    "Subscription",
    "UnstableModelError",
    "cluster",
    "fit",
    "load_demonstrations",
    "load_learner",
    "load_model",
    "plot",
    "set_log_level",
]
