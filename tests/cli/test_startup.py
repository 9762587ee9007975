"""What a fresh process pays before its first fit: no torch._dynamo, no renderer, no trimesh."""

from __future__ import annotations

import subprocess
import sys


def _modules_after(code: str, names: tuple[str, ...]) -> list[str]:
    probe = f"{code}; import sys; print(sorted(m for m in {names!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return eval(out.stdout.strip().splitlines()[-1])  # noqa: S307 - our own printed list


def test_fitting_imports_roma_without_torch_dynamo():
    code = "import smplify.fitting.fitter, roma, torch; assert roma.rotvec_to_rotmat(torch.zeros(1, 3)).shape == (1, 3, 3)"
    assert _modules_after(code, ("roma", "torch._dynamo")) == ["roma"]


def test_torch_compile_still_gets_the_real_dynamo():
    code = ("import smplify.fitting.fitter, torch; f = torch.compile(lambda a: a + 1, backend='eager'); "
            "assert float(f(torch.ones(1))) == 2.0")
    assert _modules_after(code, ("torch._dynamo",)) == ["torch._dynamo"]


def test_the_cli_parser_imports_no_heavy_module():
    code = "from smplify.cli.main import parse; parse(['x.jpg', '--out', 'o'])"
    assert _modules_after(code, ("torch", "cv2", "trimesh", "onnxruntime", "pyrender")) == []
