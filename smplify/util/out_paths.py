"""Output folder names made from input names, and the check that every output stays inside ``--out``.

The rule (README, "Outputs"): each input writes to ``--out/<name>``, where ``<name>`` is the
input's file stem (a frame folder's name) made safe:

1. Unicode is NFC-normalised; path separators, NUL and other control characters become ``_``.
2. Leading and trailing dots and spaces are dropped (``...jpg`` has stem ``..``), so no name can
   be ``.`` or ``..`` or hidden; a name left empty becomes ``input``.
3. The name is cut to :data:`MAX_NAME_BYTES` bytes of UTF-8 (room for ``_keypoints.json`` within
   the usual 255-byte limit), at a character boundary.
4. Names are compared case-insensitively (macOS and Windows folders are). Inputs that share a
   name but not an extension get ``<name>_<ext>`` (``a.jpg``, ``a.png`` -> ``a_jpg``, ``a_png``);
   a name still taken gets ``-2``, ``-3``, ... in input order (``a/img.jpg``, ``b/img.jpg`` ->
   ``img``, ``img-2``).

:func:`inside` then resolves a path (following symlinks) and refuses it unless it lies inside
the resolved ``--out``: a symlink inside ``--out`` that points elsewhere is never written through.
"""

from __future__ import annotations

import os
import re
import unicodedata
from pathlib import Path
from typing import Iterable

from smplify.errors import OutputError

__all__ = ["MAX_NAME_BYTES", "safe_name", "output_names", "inside"]

MAX_NAME_BYTES = 120
_UNSAFE = re.compile(r"[\x00-\x1f\x7f/\\]")


def safe_name(name: str, fallback: str = "input") -> str:
    """One safe path component from ``name`` (rules 1-3 of the module docstring).

    >>> safe_name(".."), safe_name("a/b\\\\c"), safe_name(" .hidden. "), safe_name("Ünï cødé")
    ('input', 'a_b_c', 'hidden', 'Ünï cødé')
    """
    s = _UNSAFE.sub("_", unicodedata.normalize("NFC", name)).strip(". ")
    b = s.encode("utf-8")[:MAX_NAME_BYTES]
    s = b.decode("utf-8", "ignore").rstrip(". ")
    return s or fallback


def _stem(p: Path | str) -> tuple[str, str]:
    """(stem, lower-case extension) of a file, or (name, '') of a folder given with a trailing '/'."""
    s = str(p)
    if s.endswith(("/", os.sep)) or Path(s).is_dir():
        return Path(s.rstrip("/" + os.sep)).name, ""
    p = Path(s)
    return p.stem, p.suffix.lstrip(".").lower()


def output_names(inputs: Iterable[Path | str], fallback: str = "input") -> list[str]:
    """Distinct safe folder names, one per input, in input order (rule 4 of the module docstring)."""
    parts = [(safe_name(st, fallback), ext) for st, ext in map(_stem, inputs)]
    exts: dict[str, set[str]] = {}
    for n, e in parts:
        exts.setdefault(n.casefold(), set()).add(e)
    wanted = [n if len(exts[n.casefold()]) == 1 or not e else safe_name(f"{n}_{e}") for n, e in parts]
    taken: set[str] = set()
    out = []
    for n in wanted:
        name, k = n, 1
        while name.casefold() in taken:
            k += 1
            name = f"{n}-{k}"
        taken.add(name.casefold())
        out.append(name)
    return out


def inside(out_root: Path | str, path: Path | str) -> Path:
    """``path``, after checking that it resolves (symlinks followed) to a place inside ``out_root``.

    Raises:
        OutputError: naming the path and where it leads, when it would leave ``out_root``.
    """
    root = Path(out_root).resolve()
    real = Path(path).resolve()
    if real != root and root not in real.parents:
        raise OutputError(f"output path {str(path)!r} leads to {str(real)!r}, outside the output folder "
                          f"{str(root)!r} (a symlink inside --out?); remove it or choose another --out")
    return Path(path)
