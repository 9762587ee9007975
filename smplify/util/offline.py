"""Keep every process that imports smplify offline: no telemetry, no data left under ``~/.cache/Microsoft``.

onnxruntime (1.32 on PyPI) ships a telemetry client that, about nine seconds into a process
holding an ``InferenceSession``, resolves ``mobile.events.data.microsoft.com`` and keeps a
device id plus an event database under ``~/.cache/Microsoft/DeveloperTools/.onnxruntime``.
``onnxruntime.disable_telemetry_events()`` stops only part of it. The native library reads
``ORT_DISABLE_TELEMETRY`` once, when it loads, and with it set makes no socket, no DNS query and
opens no file of its own (strace-counted: docs/benchmarks.md, "Reliability"). So the variable must
be in the environment before ``import onnxruntime``: :func:`install` runs from
``smplify/__init__.py``, the first module any smplify import executes, and child processes
inherit it through the environment.
"""

from __future__ import annotations

import os
import sys
import warnings

# Environment settings that switch a library's telemetry off before it loads.
OFFLINE_ENV = {"ORT_DISABLE_TELEMETRY": "1"}


def install() -> None:
    """Set :data:`OFFLINE_ENV` in ``os.environ`` (overriding a user's value: the promise is offline)."""
    os.environ.update(OFFLINE_ENV)
    ort = sys.modules.get("onnxruntime")
    if ort is not None and hasattr(ort, "disable_telemetry_events"):
        # Loaded before smplify: the variable came too late for its native library.
        ort.disable_telemetry_events()
        warnings.warn("onnxruntime was imported before smplify, so its telemetry may still run; "
                      "import smplify first (or set ORT_DISABLE_TELEMETRY=1) to keep the process offline",
                      RuntimeWarning, stacklevel=3)
