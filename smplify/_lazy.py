"""Lazy package exports: a package's public names imported on first use (PEP 562).

Keeps ``import smplify.detectors`` / ``smplify.io`` / ``smplify.priors`` free of torch, OpenCV and
onnxruntime until a name that needs them is touched.
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable

__all__ = ["lazy_exports"]


def lazy_exports(package: str, table: dict[str, str], public: list[str], *,
                 missing_is_attribute_error: bool = False) -> tuple[Callable, Callable]:
    """Module ``__getattr__`` and ``__dir__`` for ``package``.

    Args:
        package: the package's ``__name__``.
        table: public name -> module that defines it.
        public: the package's ``__all__``.
        missing_is_attribute_error: turn an ImportError of the defining module into an
            AttributeError that names it (so ``hasattr`` answers False for an optional part).
    """

    def __getattr__(name: str):
        mod = table.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        try:
            value = getattr(importlib.import_module(mod), name)
        except (ImportError, AttributeError) as exc:
            if not missing_is_attribute_error:
                raise
            raise AttributeError(f"{package}.{name} is not available ({exc})") from exc
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(public))

    return __getattr__, __dir__
