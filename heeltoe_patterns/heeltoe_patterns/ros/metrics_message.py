"""The one conversion of a pattern's metrics (``pattern_store.PatternMetrics``) to heeltoe_msgs/GaitMetrics.

The pattern server sends a stored pattern's metrics through it, the optimiser a scored gait's
(after ``heeltoe_optimizer.optimum_pattern.pattern_metrics``), so both answer with the same
fields for the same gait.  Units: the message's margin in m (the record's in mm), energies J/m,
peaks N m and W in ``JOINT_NAMES`` order (NaN for a gait the planner refused, 0 for a joint a
stored pattern does not name).
"""

from __future__ import annotations

from heeltoe_msgs.msg import GaitMetrics
from heeltoe_patterns.pattern_store import PatternMetrics
from heeltoe_planner.robot_model import JOINT_NAMES


def metrics_message(metrics: PatternMetrics, double_support_split: str) -> GaitMetrics:
    """``metrics`` as a message; ``double_support_split`` the split its dynamics used (a stored
    pattern's provenance names it).  Fields the record lacks (a pattern stored before they were
    recorded) keep the message's defaults: 0 energies, '' constraints."""
    return GaitMetrics(
        energy_per_metre=float(metrics.energy_per_metre),
        energy_per_metre_absolute=0.0 if metrics.energy_per_metre_absolute is None else float(metrics.energy_per_metre_absolute),
        net_work_per_metre=0.0 if metrics.net_work_per_metre is None else float(metrics.net_work_per_metre),
        stability_margin=float(metrics.stability_margin_mm) / 1000.0,
        feasible=bool(metrics.feasible),
        infeasibility_reasons=list(metrics.reasons),
        joint_names=list(JOINT_NAMES),
        peak_torque=[float(metrics.peak_torque.get(name, 0.0)) for name in JOINT_NAMES],
        peak_power=[float(metrics.peak_power.get(name, 0.0)) for name in JOINT_NAMES],
        double_support_split=str(double_support_split),
        constraints="" if metrics.constraints is None else metrics.constraints,
        realisable=bool(metrics.realisable),
        checks_passed=list(metrics.checks_passed),
        realisability_reasons=list(metrics.realisability_reasons),
    )
