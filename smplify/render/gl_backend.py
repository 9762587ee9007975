"""Choose the offscreen OpenGL platform (EGL or OSMesa) before OpenGL is imported.

PyOpenGL binds to one platform, read from ``PYOPENGL_PLATFORM``, the first time ``OpenGL`` is
imported in a process, and a broken GL driver can crash the process instead of raising. So each
candidate is tried in a child process (create the context pyrender would, with pyrender's own
platform code, and compile a GLSL 3.30 shader); the first that works is written into
``os.environ["PYOPENGL_PLATFORM"]`` of this process before pyrender is imported here. The
decision is cached per process, and passed to child processes through ``SMPLIFY_GL_PLATFORM``
(a platform name, or ``none``) so they skip the probe.

Order tried: the platform in ``PYOPENGL_PLATFORM`` if the user set one, then ``egl`` (GPU or
Mesa's surfaceless driver), then ``osmesa`` (pure software Mesa), and on a desktop (macOS,
Windows, or ``DISPLAY`` set) the windowing default. When EGL turns out to run on Mesa's CPU
driver (llvmpipe) and the user did not ask for EGL, OSMesa is preferred if it works: same CPU,
no multisampling, about twice as fast. If OpenGL was already imported in this process, only its
platform can be used.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading

__all__ = ["choose_gl_platform", "last_failure", "probe_platform", "reset_cache", "PROBE_TIMEOUT_S"]

PROBE_TIMEOUT_S = 40.0
DEFAULT = "default"  # the windowing platform (pyglet): PYOPENGL_PLATFORM unset

# Full probe (windowing platform): import pyrender, draw one triangle, check the depth buffer.
_PROBE = r"""
import numpy as np
import pyrender
r = pyrender.OffscreenRenderer(16, 16)
prim = pyrender.Primitive(positions=np.array([[-1, -1, -2], [1, -1, -2], [0, 1, -2]], np.float32),
                          indices=np.array([[0, 1, 2]], np.uint32),
                          material=pyrender.MetallicRoughnessMaterial())
s = pyrender.Scene()
s.add(pyrender.Mesh([prim]))
s.add(pyrender.IntrinsicsCamera(8.0, 8.0, 8.0, 8.0))
c, d = r.render(s)
r.delete()
if (d > 0).sum() < 10:
    raise SystemExit("rendered nothing")
print("SMPLIFY_GL_OK")
"""

# Light probe (EGL, OSMesa; ~4x faster): pyrender's own platform classes, loaded without importing
# the pyrender package (and trimesh etc.), create the same context pyrender will, then compile a
# GLSL 3.30 shader as pyrender's need.
_PROBE_LIGHT = r"""
import importlib, importlib.util, os, sys, types
name = sys.argv[1]
spec = importlib.util.find_spec("pyrender")
pkg = types.ModuleType("_smplify_gl_probe")
pkg.__path__ = [os.path.join(os.path.dirname(spec.origin), "platforms")]
sys.modules["_smplify_gl_probe"] = pkg
if name == "egl":
    mod = importlib.import_module("_smplify_gl_probe.egl")
    p = mod.EGLPlatform(16, 16, device=mod.get_device_by_index(int(os.environ.get("EGL_DEVICE_ID", "0"))))
else:
    mod = importlib.import_module("_smplify_gl_probe.osmesa")
    p = mod.OSMesaPlatform(16, 16)
p.init_context()
p.make_current()
from OpenGL import GL
sh = GL.glCreateShader(GL.GL_FRAGMENT_SHADER)
GL.glShaderSource(sh, "#version 330 core\nout vec4 c;\nvoid main() { c = vec4(1.0); }\n")
GL.glCompileShader(sh)
if not GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS):
    raise SystemExit("cannot compile a GLSL 3.30 shader")
print("SMPLIFY_GL_OK", GL.glGetString(GL.GL_RENDERER).decode(errors="replace"))
"""

_CPU_DRIVERS = ("llvmpipe", "softpipe", "swrast")
_renderer_names: dict[str, str] = {}  # platform -> GL_RENDERER string of its probe
_lock = threading.Lock()
_decided = False
_choice: str | None = None
_failures: list[str] = []


def _env_for(platform: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("SMPLIFY_GL_PLATFORM", None)
    if platform == DEFAULT:
        env.pop("PYOPENGL_PLATFORM", None)
    else:
        env["PYOPENGL_PLATFORM"] = platform
    return env


def _start(platform: str) -> subprocess.Popen:
    args = ["-c", _PROBE] if platform == DEFAULT else ["-c", _PROBE_LIGHT, platform]
    return subprocess.Popen([sys.executable, *args], env=_env_for(platform),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            text=True)


def _finish(platform: str, proc: subprocess.Popen, timeout: float) -> tuple[bool, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return False, f"{platform}: timed out after {timeout:.0f} s"
    if proc.returncode == 0 and "SMPLIFY_GL_OK" in out:
        _renderer_names[platform] = out.split("SMPLIFY_GL_OK", 1)[1].strip().lower()
        return True, ""
    lines = [ln for ln in (err or "").strip().splitlines() if ln.strip()]
    why = lines[-1] if lines else (f"exit code {proc.returncode}" if proc.returncode >= 0
                                   else f"crashed (signal {-proc.returncode})")
    return False, f"{platform}: {why[:200]}"


def probe_platform(platform: str, timeout: float = PROBE_TIMEOUT_S) -> tuple[bool, str]:
    """Try ``platform`` (``egl``, ``osmesa`` or ``default``) in a child process.

    Returns:
        ``(works, reason)``; ``reason`` says why it failed (empty when it works).
    """
    return _finish(platform, _start(platform), timeout)


def _candidates() -> list[str]:
    user = os.environ.get("PYOPENGL_PLATFORM")
    if "OpenGL" in sys.modules:  # already bound: nothing else can be used in this process
        if user not in ("egl", "osmesa"):
            _failures.append("OpenGL was imported before smplify chose a platform, so only "
                             f"PYOPENGL_PLATFORM={user or '(unset)'} can be used; set PYOPENGL_PLATFORM=egl "
                             "or osmesa before importing pyrender/OpenGL")
        return [user or DEFAULT]
    if user and user not in ("egl", "osmesa"):
        _failures.append(f"PYOPENGL_PLATFORM={user}: pyrender renders offscreen only with egl or osmesa")
        user = None
    order = ([user] if user else []) + ["egl", "osmesa"]
    if sys.platform in ("darwin", "win32") or os.environ.get("DISPLAY"):
        order.append(DEFAULT)
    return list(dict.fromkeys(order))


def _probe_all(cands: list[str]) -> str | None:
    """Probe ``cands`` in parallel child processes; the first (in order) that works, or ``None``."""
    procs = []
    for c in cands:
        try:
            procs.append((c, _start(c)))
        except OSError as e:
            _failures.append(f"{c}: cannot start a probe process ({e})")
    results = {c: _finish(c, p, PROBE_TIMEOUT_S) for c, p in procs}
    _failures.extend(r for ok, r in results.values() if not ok)
    return next((c for c in cands if results.get(c, (False, ""))[0]), None)


def choose_gl_platform() -> str | None:
    """The OpenGL platform to use in this process, or ``None`` if none works.

    On success ``os.environ["PYOPENGL_PLATFORM"]`` is set accordingly (unset for ``default``)
    and ``SMPLIFY_GL_PLATFORM`` records the choice for child processes. Never imports OpenGL
    itself. The first candidate is probed alone; if it fails, the others are probed at once (in
    parallel child processes) and the first in the order above that works wins. Costs about
    0.3 s (a child Python process), once per process.
    """
    global _decided, _choice
    with _lock:
        if _decided:
            return _choice
        inherited = os.environ.get("SMPLIFY_GL_PLATFORM")
        if inherited:
            _choice = None if inherited == "none" else inherited
            if inherited == "none":
                _failures.append("a parent process found no working OpenGL (SMPLIFY_GL_PLATFORM=none)")
        else:
            cands = _candidates()
            _choice = _probe_all(cands[:1]) or _probe_all(cands[1:])
            # EGL on Mesa's CPU driver multisamples and is ~2x slower than OSMesa on the same CPU:
            # unless the user asked for EGL, prefer OSMesa when EGL has no hardware behind it.
            if (_choice == "egl" and _renderer_names.get("egl", "").startswith(_CPU_DRIVERS)
                    and os.environ.get("PYOPENGL_PLATFORM") != "egl" and "osmesa" in cands
                    and "OpenGL" not in sys.modules and _probe_all(["osmesa"])):
                _choice = "osmesa"
        if _choice is not None and "OpenGL" not in sys.modules:
            if _choice == DEFAULT:
                os.environ.pop("PYOPENGL_PLATFORM", None)
            else:
                os.environ["PYOPENGL_PLATFORM"] = _choice
        os.environ["SMPLIFY_GL_PLATFORM"] = _choice or "none"
        _decided = True
        return _choice


def last_failure() -> str:
    """Why the platforms that were tried failed (``"; "``-joined), or ``""``."""
    return "; ".join(_failures)


def reset_cache() -> None:
    """Forget the decision (for tests; a process that imported OpenGL stays bound to it)."""
    global _decided, _choice
    with _lock:
        _decided, _choice = False, None
        _failures.clear()
        _renderer_names.clear()
