"""Adult standing height (stature) by sex, from published anthropometric statistics.

Source: C. D. Fryar, M. D. Carroll, Q. Gu, J. Afful, C. L. Ogden, *Anthropometric reference data
for children and adults: United States, 2015-2018*, National Center for Health Statistics,
Vital and Health Statistics Series 3, No. 46 (2021), the NHANES measured heights of adults aged
20 and over: men mean 175.3 cm (5th-95th percentiles 162.8-187.6), women mean 161.3 cm
(150.0-172.7). The standard deviations below are the 5th-95th percentile spans divided by 3.29
(their width for a normal distribution): 7.5 and 6.9 cm. One country's adults; the world's
means are a few centimetres lower (NCD Risk Factor Collaboration, eLife 2016;5:e13410), well
inside one standard deviation.

anny's ``gender`` phenotype runs from 0 (male) to 1 (female); a body in between gets the
mixture's mean and deviation interpolated linearly (:func:`height_stats`). The statistics are of
adults: a child's height should be given by the user (``height``), not drawn from this prior.
"""

from __future__ import annotations

import torch

__all__ = ["MALE_MEAN_M", "MALE_SD_M", "FEMALE_MEAN_M", "FEMALE_SD_M", "height_stats"]

MALE_MEAN_M, MALE_SD_M = 1.753, 0.075
FEMALE_MEAN_M, FEMALE_SD_M = 1.613, 0.069


def height_stats(gender: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(mean, sd)`` adult stature in metres for anny ``gender`` values ``(B,)`` in [0, 1]."""
    g = gender.clamp(0.0, 1.0)
    return MALE_MEAN_M + (FEMALE_MEAN_M - MALE_MEAN_M) * g, MALE_SD_M + (FEMALE_SD_M - MALE_SD_M) * g
