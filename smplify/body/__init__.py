"""Body models: the `BodyModel` interface, the anny default and SMPL-family adapters."""

from smplify.body.base import BodyModel, BodyOutput
from smplify.body.registry import load_body_model

__all__ = ["BodyModel", "BodyOutput", "AnnyBody", "load_body_model"]


def __getattr__(name: str):
    # AnnyBody is imported lazily so that `import smplify.body` stays light.
    if name == "AnnyBody":
        from smplify.body.anny_model import AnnyBody

        return AnnyBody
    raise AttributeError(f"module 'smplify.body' has no attribute {name!r}")
