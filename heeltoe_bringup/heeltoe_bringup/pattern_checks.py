"""The main job's own checks of its patterns: realisability under the physical split, and the
complete walk in MuJoCo (served or stored)."""

from __future__ import annotations

import math
from typing import Any

from heeltoe_bringup.run_settings import SERVED_CYCLES, RunSettings, say
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective


def physical_check(parameters_message, objective: str) -> dict:
    """The pattern's realisability and energy under the physical (constrained) split, whatever
    split the run used: margin (mm), contact feasibility, joint-limit headroom (deg), J/m."""
    from heeltoe_optimizer.evaluation import EvaluationSettings, cached_model, evaluate_gait
    from heeltoe_optimizer.penalties import ViolationKind
    from heeltoe_planner.ros.messages import parameters_from_message

    metrics = evaluate_gait(parameters_from_message(parameters_message), cached_model(None),
                            EvaluationSettings(objective=Objective(objective)))
    if metrics.realisability is None:
        return {"realisable": False, "reasons": metrics.reasons}
    contact = metrics.realisability.check(ViolationKind.CONTACT_FORCES)
    position = metrics.realisability.check(ViolationKind.JOINT_POSITION)
    if contact is None or position is None:  # evaluate_gait runs both on every planned gait
        raise RuntimeError(f"the realisability report lacks the contact or joint-position check: {metrics.reasons}")
    return {"realisable": metrics.realisable, "energy_per_metre": metrics.energy_per_metre,
            "stability_margin_mm": metrics.stability_margin_mm,
            "contact": "all samples" if contact.passed else
                       f"{-100 * contact.headroom:.0f} % of samples fail, first at {contact.first_time:.3f} s",
            "joint_limit_headroom_deg": math.degrees(position.headroom),
            "first_failure_time": metrics.realisability.first_failure_time,
            "failed": [f"{check.kind}: {check.detail}" for check in metrics.realisability.checks if not check.passed]}


def physics_check_of(pattern) -> dict:
    """The served pattern's complete walk checked in MuJoCo: verdict figures and a summary line."""
    from heeltoe_optimizer.walk_check import check_walk
    from heeltoe_planner.errors import GaitPlanningError
    from heeltoe_planner.robot_model import load_robot_model
    from heeltoe_planner.ros.messages import parameters_from_message
    from heeltoe_planner.walk import WalkParameters

    try:
        check = check_walk(parameters_from_message(pattern.parameters), load_robot_model(),
                           WalkParameters(cycles=SERVED_CYCLES))
    except GaitPlanningError as error:
        return {"passed": False, "realisable": False, "summary": f"FAILED (no complete walk: {error})"}
    return {"summary": check.verdict.summary(), **check.stored_verdict()}


def verify_stored_patterns(settings: RunSettings) -> list[dict]:
    """Every stored pattern's physics verdict, one row each (optima, then front members).

    The optimiser checks each optimum before storing it; an optimum stored without a verdict
    (an optimiser with ``physics_check: none``) is checked here and stored again with the
    verdict, its start and stop and their metrics (the server serves only patterns that passed).
    """
    from heeltoe_optimizer.walk_check import verified_pattern
    from heeltoe_patterns.pattern_store import FRONT_OBJECTIVE, PatternStore
    from heeltoe_planner.robot_model import load_robot_model

    model = load_robot_model()
    rows: list[dict[str, Any]] = []
    with PatternStore(settings.store_path, model.fingerprint) as store:
        for summary in (s for objective in OBJECTIVES for s in store.list(objective)):
            if not summary.physics_checked:
                store.put(verified_pattern(store.get_by_id(summary.id), model, SERVED_CYCLES))
        for summary in (s for objective in (*OBJECTIVES, FRONT_OBJECTIVE) for s in store.list(objective)):
            metrics = store.get_by_id(summary.id).metrics
            physics = dict(metrics.physics or {})
            rows.append({"id": summary.id, "objective": summary.objective, "speed": summary.speed,
                         "front_id": summary.front_id, "front_member": summary.front_member,
                         "checked": summary.physics_checked, "passed": summary.physics_passed,
                         "reason": summary.physics_reason,
                         **{name: physics.get(name) for name in ("drift", "cop_zmp_rms", "max_trunk_pitch", "fell")},
                         "segments": metrics.segments})
            if summary.objective != FRONT_OBJECTIVE:
                say(f"physics check, {summary.objective} at {3.6 * summary.speed:.2f} km/h: "
                    + ("passed" if summary.physics_passed else f"FAILED ({summary.physics_reason})"))
    members = [row for row in rows if row["objective"] == FRONT_OBJECTIVE]
    if members:
        say(f"physics check of front members: {sum(row['checked'] for row in members)} of {len(members)} checked, "
            f"{sum(row['passed'] for row in members)} passed")
    return rows
