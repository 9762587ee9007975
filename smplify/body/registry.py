"""Pick a body model by name: ``"anny"`` (the embedded default) or an SMPL-family file.

Specs: ``"anny"``; ``"anny-hands-face"`` (anny with three-phalanx fingers, jaw, eyes and 52 face
units, for keypoints with hands or face: :mod:`smplify.body.anny_hands_face`); ``"smpl:PATH"``,
``"smplh:PATH"``, ``"smplx:PATH"`` (the user's own official
``.npz`` / ``.pkl`` model file). Each model is built once per process and reused.
"""

from __future__ import annotations

import threading

import torch

from smplify.body.base import BodyModel
from smplify.errors import ConfigError

__all__ = ["load_body_model", "clear_body_model_cache", "hands_face_spec", "base_spec"]

_MODELS: dict[tuple[str, str], BodyModel] = {}
_LOCK = threading.Lock()
_SMPL_KINDS = ("smpl", "smplh", "smplx")


def load_body_model(spec: str = "anny", device: str | torch.device | None = None) -> BodyModel:
    """The body model for ``spec`` (float32, on ``device``, default CPU), built once per process.

    Raises:
        ConfigError: an unknown spec. ModelFileError: a missing or corrupt model / cache file.
    """
    spec = spec.strip()
    kind, _, path = spec.partition(":")
    kind = kind.lower()
    dev = torch.device(device) if device is not None else torch.device("cpu")
    key = (f"{kind}:{path}" if path else kind, str(dev))
    with _LOCK:
        if key in _MODELS:
            return _MODELS[key]
        if kind == "anny" and not path:
            from smplify.body.anny_model import AnnyBody

            model: BodyModel = AnnyBody()
        elif kind == "anny-hands-face" and not path:
            from smplify.body.anny_hands_face import AnnyHandsFace

            model = AnnyHandsFace()
        elif kind in _SMPL_KINDS and path:
            from smplify.body.smpl_model import load_smpl_family

            model = load_smpl_family(path, kind)
        else:
            raise ConfigError(
                f"unknown body model {spec!r}; use 'anny', 'anny-hands-face' or 'smpl:PATH', 'smplh:PATH', "
                "'smplx:PATH' with the path of your own model file")
        model = model.to(dev).eval()
        _MODELS[key] = model
        return model


def hands_face_spec(spec: str) -> str:
    """The model spec to use when hands or face are fitted: ``"anny"`` -> ``"anny-hands-face"``;
    other specs as they are (an SMPL-X file already has fingers and a face)."""
    return "anny-hands-face" if spec.strip().lower() == "anny" else spec


def base_spec(spec: str) -> str:
    """The body model a hands-face model extends: ``"anny-hands-face"`` -> ``"anny"`` (its first
    joints and its shape are anny's); other specs as they are."""
    return "anny" if spec.strip().lower() == "anny-hands-face" else spec


def clear_body_model_cache() -> None:
    """Forget the models built so far (tests)."""
    with _LOCK:
        _MODELS.clear()
