"""The fitting engine: objective, camera, schedule, optimiser; `FitResult`."""

from smplify.fitting.result import SCHEMA_VERSION, FitQuality, FitResult, PersonFit

__all__ = ["FitResult", "PersonFit", "FitQuality", "SCHEMA_VERSION"]
