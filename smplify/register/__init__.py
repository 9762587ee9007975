"""Fitting bodies to 3D scans, point clouds and depth images (``smplify register``).

The method: read the scan in metres with +y up (:mod:`~smplify.register.inputs`,
:mod:`~smplify.register.units`); optional 3D landmarks, from a file or automatic (renders of the
scan, the bundled BlazePose, triangulation: :mod:`~smplify.register.landmarks_auto`); several
orientation starts aligned by similarity ICP (:mod:`~smplify.register.search`); pose and shape
fitted as one batch to bidirectional robust point-to-surface energies (closest points on
triangles, Geman-McClure) with the project's priors, in stages, pruning hypotheses
(:mod:`~smplify.register.fit`); optional SMPL+D rest-pose offsets with coupling and Laplacian
terms (:mod:`~smplify.register.detail`); sequences with one shape
(:mod:`~smplify.register.sequence`); colour transfer; a versioned result schema, mesh files and a
report picture (:mod:`~smplify.register.result`, :mod:`~smplify.register.writers`,
:mod:`~smplify.register.report`).
"""

from smplify.register.config import RegisterConfig, ScanStage

__all__ = ["RegisterConfig", "ScanStage", "register_scan", "register_sequence"]


def __getattr__(name):
    if name == "register_scan":
        from smplify.register.api import register_scan

        return register_scan
    if name == "register_sequence":
        from smplify.register.sequence import register_sequence

        return register_sequence
    raise AttributeError(f"module 'smplify.register' has no attribute {name!r}")
