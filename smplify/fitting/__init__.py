"""The fitting engine: objective, camera, schedule, optimiser; `FitResult`.

- :func:`fit_people` (one image, many people), :func:`fit_images` (several images as one batch)
  and :func:`fit_selected` (people with their own cameras) in :mod:`smplify.fitting.fitter`;
- the objective as registered terms (:mod:`smplify.fitting.objective`, one file per term in
  :mod:`smplify.fitting.terms`): :class:`Term`, :func:`register`;
- the search as named steps over a batch of hypotheses (:mod:`smplify.fitting.search`);
- :func:`fit_batch` (:mod:`smplify.fitting.core`): the batched core every fit builds on
  (units of ``group_size`` problems of a :class:`FitProblem`, shared shape);
- :class:`FitConfig` and its parts (:mod:`smplify.fitting.config`);
- :func:`lbfgs_batched` (:mod:`smplify.fitting.optimizer`): per-problem L-BFGS;
- :class:`FitResult` / :class:`PersonFit` / :class:`FitQuality`, the ``result.json`` schema
  (:mod:`smplify.fitting.result`).

Torch-heavy modules load on first use, so ``import smplify.fitting`` stays cheap.
"""

from smplify.fitting.result import SCHEMA_VERSION, FitQuality, FitResult, PersonFit

__all__ = ["FitResult", "PersonFit", "FitQuality", "SCHEMA_VERSION", "FitConfig", "fit_people", "fit_images",
           "fit_selected", "fit_batch", "FitProblem", "lbfgs_batched", "Term", "register"]

_LAZY = {
    "FitConfig": "smplify.fitting.config",
    "fit_people": "smplify.fitting.fitter",
    "fit_images": "smplify.fitting.fitter",
    "fit_selected": "smplify.fitting.fitter",
    "fit_batch": "smplify.fitting.core",
    "FitProblem": "smplify.fitting.problem",
    "Term": "smplify.fitting.objective",
    "register": "smplify.fitting.objective",
    "lbfgs_batched": "smplify.fitting.optimizer",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'smplify.fitting' has no attribute {name!r}")
