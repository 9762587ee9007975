"""Videos and frame batches: frame sources, tracking, sequence fitting, resumable runs.

Public entry points (imported lazily, so ``import smplify.video`` stays cheap):
:func:`fit_video` (:mod:`smplify.video.run`) and :func:`fit_videos` / :func:`fit_videos_ray`
(:mod:`smplify.video.parallel`).
"""

__all__ = ["fit_video", "fit_videos", "fit_videos_ray"]


def __getattr__(name):
    if name == "fit_video":
        from smplify.video.run import fit_video

        return fit_video
    if name in ("fit_videos", "fit_videos_ray"):
        from smplify.video import parallel

        return getattr(parallel, name)
    raise AttributeError(f"module 'smplify.video' has no attribute {name!r}")
