"""Body models: the `BodyModel` interface, the anny default and SMPL-family adapters."""

from smplify.body.base import BodyModel, BodyOutput

__all__ = ["BodyModel", "BodyOutput"]
