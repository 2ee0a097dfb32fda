"""Shared fixtures-as-functions for the pattern store tests."""

from __future__ import annotations

import numpy as np

from heeltoe_patterns.pattern_store import Objective, PatternMetrics, Provenance, WalkingPattern
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model

MODEL_FINGERPRINT = load_robot_model().fingerprint
OTHER_FINGERPRINT = "0" * 64

SAMPLES = 200
"""N of the synthetic patterns (kept small: the tests write many)."""

NAN_WITH_PAYLOAD = np.frombuffer(np.uint64(0x7FF8_0000_DEAD_BEEF).tobytes(), dtype=np.float64)[0]


def make_pattern(
    seed: int,
    objective: str = Objective.MIN_ENERGY,
    speed: float = 0.5,
    fingerprint: str = MODEL_FINGERPRINT,
) -> WalkingPattern:
    """A synthetic pattern whose every number follows from ``seed`` (so a reader can re-derive it)."""
    rng = np.random.default_rng(seed)
    n = SAMPLES
    tau = rng.normal(0.0, 50.0, (n, 6))
    tau[0, 0] = NAN_WITH_PAYLOAD
    tau[0, 1] = -0.0
    tau[0, 2] = np.inf
    tau[0, 3] = 5e-324  # smallest subnormal
    arrays = {
        "time": np.arange(n) * (1.2 / n),
        "q": rng.normal(size=(n, 9)),
        "qd": rng.normal(size=(n, 9)),
        "qdd": rng.normal(size=(n, 9)),
        "tau": tau,
        "wrench": rng.normal(size=(n, 2, 3)),
        "zmp": rng.normal(size=n),
        "support_interval": rng.normal(size=(n, 2)),
        "phase": rng.integers(0, 4, size=(n, 2)).astype(np.int8),
    }
    peaks = rng.uniform(10.0, 90.0, 12)
    return WalkingPattern(
        model_fingerprint=fingerprint,
        objective=objective,
        speed=speed,
        parameters={"step_length": float(rng.uniform(0.2, 0.5)), "T_c": float(rng.uniform(0.5, 1.0))},
        metrics=PatternMetrics(
            energy_per_metre=float(rng.uniform(50, 300)),
            stability_margin_mm=float(rng.uniform(5, 40)),
            peak_torque=dict(zip(JOINT_NAMES, map(float, peaks[:6]))),
            peak_power=dict(zip(JOINT_NAMES, map(float, peaks[6:]))),
            feasible=bool(seed % 2),
            reasons=() if seed % 2 else ("zmp leaves support polygon",),
        ),
        arrays=arrays,
        joint_names=JOINT_NAMES,
        provenance=Provenance(
            package_version="0.1.0",
            seed=seed,
            ga_settings={"population": 40, "generations": 25, "crossover": 0.9},
            double_support_split="constrained",
            created_utc=f"2026-05-01T12:00:{seed % 60:02d}.{seed:06d}+00:00",
        ),
    )


def assert_same_pattern(actual: WalkingPattern, expected: WalkingPattern) -> None:
    """Equal content, arrays bit for bit (dtype, shape and bytes)."""
    assert actual.model_fingerprint == expected.model_fingerprint
    assert actual.objective == expected.objective
    assert actual.speed == expected.speed
    assert dict(actual.parameters) == dict(expected.parameters)
    assert actual.metrics == expected.metrics
    assert tuple(actual.joint_names) == tuple(expected.joint_names)
    assert actual.provenance == expected.provenance
    assert sorted(actual.arrays) == sorted(expected.arrays)
    for name, array in expected.arrays.items():
        got = actual.arrays[name]
        assert got.dtype == array.dtype, name
        assert got.shape == array.shape, name
        assert got.tobytes() == np.ascontiguousarray(array).tobytes(), name
