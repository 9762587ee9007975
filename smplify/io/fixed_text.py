"""`fixed_lines`: rows of floats as fixed-point text lines, formatted by numpy in one pass.

Python's ``"%.8f" % value`` costs about 0.35 us a number with the GIL held: 31 ms for one
person's OBJ positions and normals (41k numbers each), which stalled the fitting threads while a
batch's meshes were written. Here the digits come from integer arithmetic on whole arrays
(about 10x faster). The numbers are those of ``"%.{decimals}f"`` (the last digit may differ
by one where the value lies within float64 rounding of a half unit); a value's field is padded on
the left with spaces to the array's widest integer part, which every OBJ reader skips as
whitespace.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fixed_lines"]


def _tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(10000, 4)`` ASCII of 0..9999 zero-padded and space-padded, and each one's digit count."""
    n = np.arange(10000)
    zero = (48 + n[:, None] // 10 ** np.arange(3, -1, -1) % 10).astype(np.uint8)
    lead = n[:, None] < 10 ** np.arange(3, -1, -1)
    lead[:, -1] = False
    space = np.where(lead, np.uint8(ord(" ")), zero)
    return zero, space, 4 - lead.sum(1)


_ZERO, _SPACE, _DIGITS = _tables()


def _fields(a: np.ndarray, decimals: int) -> np.ndarray | None:
    """``(N,)`` float64 -> ``(N, W)`` uint8 ASCII: ``" "`` and right-aligned ``[-]int.frac``
    (``None`` for integer parts of 10000 or more)."""
    scale = 10 ** decimals
    ip, fp = np.divmod(np.rint(np.abs(a) * scale).astype(np.int64), scale)
    top = int(ip.max())
    if top >= 10000:
        return None
    n_int = len(str(top))
    out = np.empty((len(a), 3 + n_int + decimals), np.uint8)
    out[:, 0] = ord(" ")
    out[:, 1] = ord(" ")
    out[:, 2:2 + n_int] = _SPACE[ip, 4 - n_int:]
    neg = np.flatnonzero(np.signbit(a))
    out[neg, 1 + n_int - _DIGITS[ip[neg]]] = ord("-")
    out[:, 2 + n_int] = ord(".")
    col = 3 + n_int + decimals
    while decimals > 0:  # four digits at a time, from the right
        k = min(4, decimals)
        fp, chunk = np.divmod(fp, 10 ** k)
        out[:, col - k:col] = _ZERO[chunk, 4 - k:]
        col, decimals = col - k, decimals - k
    return out


def fixed_lines(prefix: str, rows: np.ndarray, decimals: int) -> bytes:
    """``prefix`` and the ``(N, C)`` values of each row, ``decimals`` after the point, one line a row.

    E.g. ``fixed_lines("v", vertices, 8)`` -> ``b"v  0.12345678 -1.00000000  2.50000000\\n..."``.
    """
    rows = np.asarray(rows, np.float64)
    n, c = rows.shape
    if n == 0:
        return b""
    cols = _fields(rows.ravel(), decimals)
    if cols is None:  # far from the origin (10 km and more): Python's formatting
        return ((f"{prefix}" + f" %.{decimals}f" * c + "\n") * n % tuple(rows.ravel().tolist())).encode()
    cols = cols.reshape(n, -1)  # the row's values side by side
    head = np.frombuffer(prefix.encode(), np.uint8)
    line = np.concatenate([np.broadcast_to(head, (n, len(head))), cols,
                           np.full((n, 1), ord("\n"), np.uint8)], axis=1)
    return line.tobytes()
