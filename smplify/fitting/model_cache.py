"""Caches that belong to one body model object (built priors, rest keypoints, retrieval banks).

Keyed by the model object itself, held weakly: an entry goes when its model is collected, and
a model built later never sees another's entries (an ``id()`` key can be reused by a new object
at the same address). Values that hold their model (the capsule penalty does) keep it alive,
as the body registry's own cache does anyway.
"""

from __future__ import annotations

import threading
import weakref

__all__ = ["per_model"]

_CACHES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()


def per_model(body) -> dict:
    """The cache ``dict`` of ``body`` (created empty on first use)."""
    with _LOCK:
        d = _CACHES.get(body)
        if d is None:
            d = _CACHES[body] = {}
        return d
