"""The registration result and its versioned JSON schema (``result.json``).

Schema ``smplify.registration``, version 1. Top-level keys:

- ``schema``, ``schema_version``, ``source`` (the scan), ``body_model``;
- ``params``: ``pose`` ``(J-1, 3)`` axis-angle radians, ``shape`` ``(S,)``, ``global_orient``
  ``(3,)``, ``transl`` ``(3,)`` metres, in the *registration frame* (the body model's
  conventions, :mod:`smplify.body.base`: metres, +y up);
- ``frame``: ``units`` and ``up`` of the input (given or detected) and ``input_from_registration``,
  the ``4 x 4`` matrix taking registration-frame points to the input file's coordinates and
  units (meshes are written in the input's frame with it);
- ``facing``: the body's front ``(3,)`` (registration frame);
- ``landmarks``: ``{"source", "points": {name: [x, y, z]}}`` (registration frame) or ``null``;
- ``detail``: ``"off"`` or ``"offsets"``;
- ``metrics`` (mm): ``scan_to_fit`` and ``scan_to_fit_detail`` (each scan point to the fit's
  surface: ``mean``, ``median``, ``p90``), ``fit_to_scan`` (each fit vertex where the scan has
  data to its nearest scan point), ``far_fraction`` (scan points over 5 cm from the fit);
- ``hypotheses``: the stages' logs (``name``, ``seconds``, ``iterations``, ``kept``);
- ``timings`` (seconds), ``warnings``, ``outputs`` (file names in the output folder).

Readers must check ``schema`` and ``schema_version``; new keys may be added within a version.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from smplify.errors import InputFileError

__all__ = ["SCHEMA", "SCHEMA_VERSION", "RegistrationResult", "read_registration"]

SCHEMA = "smplify.registration"
SCHEMA_VERSION = 1


def _l(a):
    return np.round(np.asarray(a, np.float64), 6).tolist()


@dataclasses.dataclass
class RegistrationResult:
    """One registered scan (see the module doc for the fields' meaning and units).

    Arrays that are not in ``result.json`` (meshes, residuals) are attributes too, ``None`` once
    read back: ``vertices`` ``(V, 3)`` the fit, ``detail_vertices`` ``(V, 3)`` with ``D``,
    ``offsets`` ``(V, 3)`` rest-pose offsets, all registration frame, metres; ``residuals`` (mm):
    ``scan_to_fit`` ``(N,)`` per scan point, ``fit_to_scan`` ``(V,)`` per fit vertex, and
    ``scan_to_fit_detail`` with detail.
    """

    source: str
    body_model: str
    params: dict
    frame: dict
    facing: list
    landmarks: dict | None
    detail: str
    metrics: dict
    hypotheses: list
    timings: dict
    warnings: list
    outputs: dict = dataclasses.field(default_factory=dict)
    vertices: np.ndarray | None = None
    detail_vertices: np.ndarray | None = None
    offsets: np.ndarray | None = None
    residuals: dict | None = None

    def to_dict(self) -> dict:
        return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "source": self.source,
                "body_model": self.body_model,
                "params": {k: _l(v) for k, v in self.params.items()},
                "frame": {**self.frame, "input_from_registration": _l(self.frame["input_from_registration"])},
                "facing": _l(self.facing), "landmarks": self.landmarks, "detail": self.detail,
                "metrics": self.metrics, "hypotheses": self.hypotheses, "timings": self.timings,
                "warnings": list(self.warnings), "outputs": dict(self.outputs)}

    @classmethod
    def from_dict(cls, d: dict) -> "RegistrationResult":
        if d.get("schema") != SCHEMA:
            raise InputFileError(f"not a registration result (schema {d.get('schema')!r}, expected {SCHEMA!r})")
        if int(d.get("schema_version", 0)) > SCHEMA_VERSION:
            raise InputFileError(f"registration schema version {d.get('schema_version')} is newer than this "
                                 f"smplify reads ({SCHEMA_VERSION}); upgrade smplify")
        return cls(source=d["source"], body_model=d["body_model"],
                   params={k: np.asarray(v, np.float32) for k, v in d["params"].items()},
                   frame={**d["frame"], "input_from_registration": np.asarray(d["frame"]["input_from_registration"])},
                   facing=d["facing"], landmarks=d.get("landmarks"), detail=d.get("detail", "off"),
                   metrics=d.get("metrics", {}), hypotheses=d.get("hypotheses", []), timings=d.get("timings", {}),
                   warnings=d.get("warnings", []), outputs=d.get("outputs", {}))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)


def read_registration(path: str | Path) -> RegistrationResult:
    """Read a ``result.json`` written by :func:`smplify.register_scan`.

    Raises:
        InputFileError: unreadable, not JSON, or not a registration result.
    """
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise InputFileError(f"{path}: cannot read a registration result ({e})") from None
    try:
        return RegistrationResult.from_dict(d)
    except (KeyError, TypeError, ValueError) as e:
        raise InputFileError(f"{path}: malformed registration result ({type(e).__name__}: {e})") from None
