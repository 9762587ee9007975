"""Import roma without importing ``torch._dynamo``.

roma (our rotation library) wraps two of its functions in ``torch._dynamo.disable`` when it is
imported, and that imports ``torch._dynamo``: about 0.9 s on a 2-core laptop, as long as torch's
own import, paid by every smplify process although smplify never compiles anything.

:func:`install` (called by ``import smplify``) adds an import hook for ``roma``: while roma's
package runs, ``torch._dynamo`` is a stand-in whose ``disable`` returns the function unchanged;
afterwards the stand-in is removed, so a later ``import torch._dynamo`` (``torch.compile``) gets the
real module. The two wrapped functions (roma's Procrustes and Horn solvers, which smplify does not
call) then behave differently only inside ``torch.compile`` with functorch transforms.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
import types

__all__ = ["install"]


def _disable(fn=None, recursive=True, **_kw):
    return fn if fn is not None else (lambda f: f)


class _Loader(importlib.abc.Loader):
    def __init__(self, loader) -> None:
        self._loader = loader

    def __getattr__(self, name):  # get_resource_reader, is_package, ... of the real loader
        return getattr(self._loader, name)

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module) -> None:
        import torch

        if "torch._dynamo" in sys.modules:
            self._loader.exec_module(module)
            return
        stand_in = types.ModuleType("torch._dynamo")
        stand_in.disable = _disable
        stand_in.is_compiling = lambda: False
        sys.modules["torch._dynamo"] = stand_in
        try:
            self._loader.exec_module(module)
        finally:
            if sys.modules.get("torch._dynamo") is stand_in:
                del sys.modules["torch._dynamo"]
            if torch.__dict__.get("_dynamo") is stand_in:
                del torch._dynamo


class _RomaFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path, target=None):
        if fullname != "roma" or "torch._dynamo" in sys.modules:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return None
        spec.loader = _Loader(spec.loader)
        return spec


def install() -> None:
    """Add the hook (once) in front of the import system's finders."""
    if not any(isinstance(f, _RomaFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _RomaFinder())
