"""Many videos: ``--workers N`` processes on one machine, or a Ray cluster (extra ``smplify[ray]``).

Each video is an independent :func:`smplify.video.run.fit_video` call writing to
``out_root/<video name>/``; a video that fails is reported in its result (``"error"``) and the
others go on. Both paths are thin wrappers over standard schedulers
(:class:`concurrent.futures.ProcessPoolExecutor`, Ray tasks); nothing here schedules by hand.
Every worker fits with one torch thread, so ``N`` workers use about ``N`` cores (plus detection).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
from pathlib import Path

from smplify.errors import ConfigError

__all__ = ["fit_videos", "fit_videos_ray", "output_dirs"]


def output_dirs(sources, out_root) -> list[Path]:
    """``out_root/<name>`` per source, distinct and safe (the rule: :mod:`smplify.util.out_paths`)."""
    from smplify.util.out_paths import inside, output_names

    return [inside(out_root, Path(out_root) / n) for n in output_names(sources, fallback="video")]


def _one(source: str, out_dir: str, kwargs: dict) -> dict:
    from smplify.video.run import fit_video

    try:
        return fit_video(source, out_dir, **kwargs) | {"out_dir": out_dir}
    except KeyboardInterrupt:
        raise
    except Exception as e:  # noqa: BLE001 - one video's failure is reported, the batch goes on
        return {"source": source, "out_dir": out_dir, "error": f"{type(e).__name__}: {e}"}


def fit_videos(sources, out_root, *, workers: int = 1, **kwargs) -> list[dict]:
    """Fit every video of ``sources`` with ``workers`` processes.

    Args:
        sources: video files / frame folders / globs / list files.
        out_root: each source writes to ``out_root/<name>/`` (see :func:`output_dirs`).
        workers: processes (1 = in this process, one video after the other).
        **kwargs: passed to :func:`~smplify.video.run.fit_video` (must be picklable for
            ``workers > 1``: a detector *spec string*, a model spec string, dataclass configs).
    Returns:
        one summary per source, in input order (``"error"`` set for a video that failed).
    """
    if workers < 1:
        raise ConfigError(f"--workers {workers} must be >= 1")
    srcs = [str(s) for s in sources]
    outs = [str(p) for p in output_dirs(srcs, out_root)]
    if workers == 1 or len(srcs) == 1:
        return [_one(s, o, kwargs) for s, o in zip(srcs, outs)]
    kwargs = dict(kwargs)
    kwargs.setdefault("progress", False)
    ctx = mp.get_context("spawn")  # torch and onnxruntime do not survive fork with threads
    with cf.ProcessPoolExecutor(max_workers=min(workers, len(srcs)), mp_context=ctx) as ex:
        futs = [ex.submit(_one, s, o, kwargs) for s, o in zip(srcs, outs)]
        return [f.result() for f in futs]


def fit_videos_ray(sources, out_root, *, address: str | None = None, num_cpus_per_video: float = 1.0,
                   local_mode: bool = False, **kwargs) -> list[dict]:
    """Shard videos across a Ray cluster: one Ray task per video.

    Args:
        sources, out_root, **kwargs: as :func:`fit_videos`; ``out_root`` must be a folder every
            node can write (a shared file system).
        address: the cluster (``"auto"``, ``"ray://host:10001"``), or ``None`` for a local Ray.
        num_cpus_per_video: CPUs Ray reserves per task.
        local_mode: for tests and debugging: Ray's local mode (tasks in this process) where the
            installed Ray still has it; newer Ray (which removed it) gets a small single-node Ray
            started on this machine instead.
    Raises:
        ConfigError: Ray is not installed (``pip install smplify[ray]``).
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("Ray is not installed; pip install 'smplify[ray]' (or use --workers N on one machine)") from None
    if not ray.is_initialized():
        init = {"address": address} if address else {}
        if local_mode:
            try:
                ray.init(ignore_reinit_error=True, log_to_driver=False, local_mode=True, **init)
            except (RuntimeError, TypeError):  # Ray >= 2.x without local mode
                ray.init(ignore_reinit_error=True, log_to_driver=False, num_cpus=2, include_dashboard=False)
        else:
            ray.init(ignore_reinit_error=True, log_to_driver=False, **init)
    srcs = [str(s) for s in sources]
    outs = [str(p) for p in output_dirs(srcs, out_root)]
    kwargs = dict(kwargs)
    kwargs.setdefault("progress", False)
    task = ray.remote(num_cpus=num_cpus_per_video)(_one)
    return ray.get([task.remote(s, o, kwargs) for s, o in zip(srcs, outs)])

