"""`detector_beside_fitting`: a detector built for the pipelines, where it runs beside the fitting."""

from __future__ import annotations

__all__ = ["detector_beside_fitting"]


def detector_beside_fitting(spec: str = "blazepose", options: dict | None = None):
    """``create_detector(spec, **options)`` with the pipelines' thread policy.

    Photos and videos detect in a thread beside the fitting (one torch thread, FitConfig.threads),
    so BlazePose gets one onnxruntime thread unless ``options`` say otherwise: onnxruntime's
    default of one thread per core spins on the fitting's core (30 photos: 41.5 CPU-s with two
    threads, 34.8 with one).
    """
    from smplify.detectors.registry import create_detector

    opts = dict(options or {})
    if spec.strip().lower() == "blazepose":
        opts.setdefault("num_threads", 1)
    return create_detector(spec, **opts)
