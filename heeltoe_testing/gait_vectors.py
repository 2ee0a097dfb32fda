"""GaitParameters <-> the vector of its Table 5 optimisation variables (m, rad), for tests."""

from __future__ import annotations

import dataclasses

import numpy as np

from heeltoe_planner.gait_parameters import OPTIMISATION_PARAMETERS, GaitParameters


def to_vector(params: GaitParameters) -> np.ndarray:
    """The OPTIMISATION_PARAMETERS of ``params`` as a float64 vector (m, rad)."""
    return np.array([getattr(params, name) for name in OPTIMISATION_PARAMETERS], dtype=float)


def from_vector(vector: np.ndarray, base: GaitParameters | None = None) -> GaitParameters:
    """``base`` (default GaitParameters()) with the OPTIMISATION_PARAMETERS set from ``vector``."""
    values = np.asarray(vector, dtype=float)
    if values.shape != (len(OPTIMISATION_PARAMETERS),):
        raise ValueError(f"expected a vector of {len(OPTIMISATION_PARAMETERS)} values, got shape {values.shape}")
    base = GaitParameters() if base is None else base
    return dataclasses.replace(base, **{name: float(v) for name, v in zip(OPTIMISATION_PARAMETERS, values)})
