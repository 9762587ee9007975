"""The fitting engine: objective, camera, schedule, optimiser; `FitResult`.

- :func:`fit_people` (one image, many people) and :func:`fit_selected` (people with their own
  cameras, e.g. many images or frames in one batch) in :mod:`smplify.fitting.fitter`;
- :func:`fit_batch` (:mod:`smplify.fitting.core`): the batched core the video fitter builds on
  (units of ``group_size`` problems, shared shape, ``extra_terms``);
- :class:`FitConfig` and its parts (:mod:`smplify.fitting.config`);
- :func:`lbfgs_batched` (:mod:`smplify.fitting.optimizer`): per-problem L-BFGS;
- :class:`FitResult` / :class:`PersonFit` / :class:`FitQuality`, the ``result.json`` schema
  (:mod:`smplify.fitting.result`).

Torch-heavy modules load on first use, so ``import smplify.fitting`` stays cheap.
"""

from smplify.fitting.result import SCHEMA_VERSION, FitQuality, FitResult, PersonFit

__all__ = ["FitResult", "PersonFit", "FitQuality", "SCHEMA_VERSION", "FitConfig", "fit_people", "fit_images",
           "fit_selected", "fit_batch", "FitProblem", "lbfgs_batched"]

_LAZY = {
    "FitConfig": "smplify.fitting.config",
    "fit_people": "smplify.fitting.fitter",
    "fit_images": "smplify.fitting.fitter",
    "fit_selected": "smplify.fitting.fitter",
    "fit_batch": "smplify.fitting.core",
    "FitProblem": "smplify.fitting.core",
    "lbfgs_batched": "smplify.fitting.optimizer",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'smplify.fitting' has no attribute {name!r}")
