"""The objective: a weighted sum of registered terms.

A :class:`Term` turns one evaluation of a batch of problems (:class:`Evaluation`: the evaluated
parameters, the bodies they pose, the problems' data rows) into an energy per problem ``(B,)``.
Terms are registered by name (:func:`register`); a stage names the terms it uses and their
weights in :attr:`StageConfig.weights <smplify.fitting.config.StageConfig.weights>`, and
:func:`build_priors` builds every registered term for one body model (the learned priors load
there). The fitter sums a stage's active terms in registration order and never looks at names.

Adding a term is one class and one call (``tests/fitting/test_objective.py`` has a whole one)::

    class WristsAboveHips(Term):
        name = "wrists_above_hips"

        def energy(self, ev, weight):
            y = ev.out.joints[..., 1]                      # (B, J), metres, +y down
            return weight * torch.relu(y[:, WRISTS] - y[:, HIPS].mean(1, keepdim=True)).sum(-1)

    register(WristsAboveHips())
    stages = tuple(s.with_weights(wrists_above_hips=10.0) for s in FitConfig().stages)
"""

from __future__ import annotations

import dataclasses
import difflib
import warnings
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Any

from smplify.errors import ConfigError
from smplify.fitting.model_cache import per_model

if TYPE_CHECKING:
    import torch

    from smplify.body.base import BodyOutput
    from smplify.fitting.config import FitConfig, PriorConfig, StageConfig
    from smplify.fitting.problem import FitProblem

__all__ = ["Term", "Evaluation", "Weights", "PriorSet", "register", "unregister", "get_term",
           "term_names", "check_weights", "build_priors", "stage_terms", "scaled"]


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """What a term sees of one evaluation of ``B`` problems (whole units, unit-major).

    Attributes:
        params: ``pose (B, J-1, 3)``, ``shape (B, S)``, ``global_orient (B, 3)``, ``transl (B, 3)``.
        out: the bodies posed by them (camera frame, metres): ``joints (B, J, 3)``, ``keypoints
            (B, K, 3)`` of the problem's layout, ``vertices (B, V, 3)`` only when an active
            term needs ``"vertices"``.
        data: the problems' data rows (:attr:`FitProblem.data`, ``(B, ...)`` each) and the rows
            the stage's terms prepared (:meth:`Term.prepare`).
        latent: ``(B, L)`` the VAE code of the pose when fitting in its latent space, else ``None``.
        stage: the stage being evaluated; config: the fit's :class:`FitConfig`.
        group_size: problems per unit (``M``; ``B`` is a multiple of it).
    """

    params: Mapping[str, torch.Tensor]
    out: BodyOutput
    data: Mapping[str, torch.Tensor]
    latent: torch.Tensor | None
    stage: StageConfig
    config: FitConfig
    group_size: int = 1


class Term:
    """One energy of the objective: subclass it, set :attr:`name`, write :meth:`energy`.

    Attributes:
        name: the name stages weight it by (:attr:`StageConfig.weights`).
        needs: what it reads beyond the keypoints and joints: problem data keys
            (:attr:`FitProblem.data`; a stage weighting the term fails when one is missing) and
            ``"vertices"`` (the full mesh, posed only when an active term needs it).
    """

    name: str = ""
    needs: frozenset[str] = frozenset()

    def build(self, body, priors: PriorConfig) -> tuple[Term | None, str]:
        """This term ready for ``body`` (a prior loaded, tables built) or ``None`` when it is
        switched off or unavailable, and a status line for :attr:`PriorSet.status` (one starting
        with ``"unavailable"`` is warned about). Default: the term itself, ``"on"``."""
        return self, "on"

    def prepare(self, stage: StageConfig, cfg: FitConfig, prob: FitProblem,
                free: tuple[str, ...]) -> Mapping[str, torch.Tensor] | None:
        """Rows ``(B, ...)`` the term derives once per stage (added to the data and gathered with
        it, e.g. per-keypoint weights), or ``None`` when the term sits this stage out. ``free``:
        the parameter blocks being optimised (``()`` when a stage only scores). Default: ``{}``."""
        return {}

    def energy(self, ev: Evaluation, weight: float) -> torch.Tensor:
        """``(B,)`` the term's energy times ``weight`` (the stage's weight, > 0) per problem."""
        raise NotImplementedError


def scaled(weight: float, e):
    """``weight * e``, and ``e`` itself for a weight of 1 (one tensor operation fewer)."""
    return e if weight == 1.0 else weight * e


_TERMS: dict[str, Term] = {}
_VERSION = [0]  # bumped by every registration: built term sets of an older registry are rebuilt


def register(term):
    """Add ``term`` (a :class:`Term`, or a Term subclass, which is instantiated) to the
    registry under its name; a name registered before is replaced in place. Returns ``term``,
    so it also serves as a class decorator."""
    obj = term() if isinstance(term, type) else term
    if not isinstance(getattr(obj, "name", None), str) or not obj.name.isidentifier():
        raise ConfigError(f"a term needs a name that is an identifier, got {getattr(obj, 'name', None)!r}")
    _TERMS[obj.name] = obj
    _VERSION[0] += 1
    return term


def unregister(name: str) -> None:
    """Remove the term ``name`` (tests, plugins); unknown names are ignored."""
    if _TERMS.pop(name, None) is not None:
        _VERSION[0] += 1


def term_names() -> tuple[str, ...]:
    """The registered terms' names, in the order their energies are summed."""
    return tuple(_TERMS)


def get_term(name: str) -> Term:
    """The registered term ``name`` (:class:`ConfigError`, with a suggestion, if there is none)."""
    if name not in _TERMS:
        raise ConfigError(f"no energy term {name!r}{_suggest(name)}")
    return _TERMS[name]


def _suggest(name: str) -> str:
    close = difflib.get_close_matches(name, _TERMS, n=1)
    return (f"; did you mean {close[0]!r}?" if close else "") + f" (terms: {', '.join(_TERMS)})"


def check_weights(weights: Mapping[str, float], where: str) -> None:
    """Every name of ``weights`` a registered term and every weight a number >= 0.

    Raises:
        ConfigError: naming ``where``, the closest registered name and the registered ones.
    """
    for name, w in weights.items():
        if name not in _TERMS:
            raise ConfigError(f"{where}: unknown energy term {name!r}{_suggest(name)}")
        if not isinstance(w, (int, float)) or isinstance(w, bool) or not w >= 0:
            raise ConfigError(f"{where}: weight {name}={w!r} must be a number >= 0")


class Weights(Mapping):
    """A read-only, hashable ``term name -> weight`` mapping (a stage's weights)."""

    def __init__(self, items: Mapping[str, float] | None = None):
        self._d = {k: float(v) for k, v in (items or {}).items()}

    def __getitem__(self, key: str) -> float:
        return self._d[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __hash__(self) -> int:
        return hash(tuple(self._d.items()))

    def __repr__(self) -> str:
        return repr(self._d)


@dataclasses.dataclass(frozen=True)
class PriorSet:
    """The registered terms built for one body model and prior configuration.

    Attributes:
        terms: name -> the built term, for the terms that are available (registration order).
        status: name -> what was built (``"gmm (...)"``, ``"l2"``, ``"off"``,
            ``"unavailable: <why>"``...), for reports and benchmarks.
        latent: the pose prior's VAE when fitting in its latent space (``decode (B, L) ->
            pose``, ``encode``, ``latent_dim``), else ``None``.
    """

    terms: Mapping[str, Term]
    status: Mapping[str, str]
    latent: Any = None


def build_priors(body, cfg: PriorConfig) -> PriorSet:
    """Every registered term built for ``body`` under ``cfg`` (cached per model, configuration
    and registry).

    Raises:
        ModelFileError: ``cfg.pose_prior`` names a learned prior that cannot be loaded.
    """
    cache = per_model(body)
    key = ("priors", cfg, _VERSION[0])
    if key not in cache:
        built, status = {}, {}
        for name, term in _TERMS.items():
            t, status[name] = term.build(body, cfg)
            if t is not None:
                built[name] = t
        for name, s in status.items():
            if s.startswith("unavailable"):
                warnings.warn(f"smplify fitting: {name} term {s}", stacklevel=2)
        latent = next((t.latent for t in built.values() if getattr(t, "latent", None) is not None), None)
        cache[key] = PriorSet(built, status, latent)
    return cache[key]


def stage_terms(priors: PriorSet, stage: StageConfig, cfg: FitConfig, prob: FitProblem,
                free: tuple[str, ...]) -> tuple[list[tuple[Term, float]], dict, frozenset]:
    """The terms active in ``stage`` (weight > 0, built, not sitting it out) with their weights,
    the rows they prepared, and everything they need.

    Raises:
        ConfigError: an active term needs problem data that ``prob`` lacks.
    """
    active, rows, needs = [], {}, set()
    for name, term in priors.terms.items():
        w = stage.weights.get(name, 0.0)
        if w <= 0:
            continue
        extra = term.prepare(stage, cfg, prob, free)
        if extra is None:
            continue
        missing = sorted(set(term.needs) - {"vertices"} - set(prob.data) - set(extra))
        if missing:
            raise ConfigError(f"stage {stage.name!r}: the {name} term needs problem data "
                              f"{', '.join(missing)}, which this fit does not have")
        active.append((term, w))
        rows.update(extra)
        needs |= set(term.needs)
    return active, rows, frozenset(needs)
