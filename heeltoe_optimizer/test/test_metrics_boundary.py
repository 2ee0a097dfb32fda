"""One metrics record past the optimiser (PatternMetrics) and one conversion to heeltoe_msgs/GaitMetrics:
the optimiser's answer for a gait and the server's for the same gait stored are the same message, and
both carry what the evaluation found (its realisability report is the truth the fields are checked against)."""

import dataclasses
import math

import numpy as np
import pytest

from heeltoe_dynamics.contacts import Split
from heeltoe_optimizer.evaluation import Constraints, EvaluationSettings, GaitMetrics, evaluate_gait
from heeltoe_optimizer.genetic import GAConfig
from heeltoe_optimizer.optimum_pattern import pattern_metrics, walking_pattern
from heeltoe_optimizer.ros.optimizer_node import metrics_to_message
from heeltoe_patterns.pattern_store import PatternMetrics, PatternStore
from heeltoe_patterns.ros.metrics_message import metrics_message
from heeltoe_planner.gait_parameters import GaitParameters, variant
from heeltoe_planner.robot_model import JOINT_NAMES, load_robot_model
from heeltoe_testing.realisability_cases import case_parameters

MODEL = load_robot_model()
PAPER = EvaluationSettings(split=Split.PSEUDOINVERSE, constraints=Constraints.PAPER)
GAITS = {
    "realisable": (case_parameters("realisable", MODEL), EvaluationSettings()),
    "ankle beyond its limit": (case_parameters("ankle", MODEL), EvaluationSettings()),
    "unreachable": (variant(GaitParameters(), "no-heel-off"), EvaluationSettings()),
    "refused by the planner": (GaitParameters(speed=-1.0), EvaluationSettings()),
    "paper setting, contacts unchecked": (GaitParameters(), PAPER),
}


def scored(name: str) -> GaitMetrics:
    """The gait's metrics; the paper setting's without the second, constrained solve (as the GA scores it)."""
    gait, settings = GAITS[name]
    return evaluate_gait(gait, MODEL, settings, check_contacts=settings.split == Split.CONSTRAINED)


@pytest.mark.parametrize("name", list(GAITS))
def test_the_message_carries_what_the_evaluation_found(name):
    metrics = scored(name)
    message = metrics_to_message(metrics)
    for field in ("energy_per_metre", "energy_per_metre_absolute", "net_work_per_metre"):
        np.testing.assert_array_equal(getattr(message, field), getattr(metrics, field), err_msg=field)
    np.testing.assert_array_equal(message.stability_margin * 1000.0, metrics.stability_margin_mm)
    assert list(message.joint_names) == list(JOINT_NAMES)
    np.testing.assert_array_equal(message.peak_torque, metrics.peak_torque)
    np.testing.assert_array_equal(message.peak_power, metrics.peak_power)
    assert (message.feasible, list(message.infeasibility_reasons)) == (metrics.feasible, metrics.reasons)
    assert (message.double_support_split, message.constraints) == (metrics.double_support_split, metrics.constraints)
    assert message.realisable == metrics.realisable
    checks = () if metrics.realisability is None else metrics.realisability.checks
    assert list(message.checks_passed) == [str(check.kind) for check in checks if check.passed]
    failed = [f"{check.kind}: {check.detail}" for check in checks if not check.passed]
    reasons = list(message.realisability_reasons)
    if metrics.realisable:
        assert reasons == [] and not failed
    elif failed:
        assert reasons == failed
    elif metrics.realisability is None:  # refused: the planner's reason is why nothing was checked
        assert reasons == metrics.reasons and math.isnan(message.energy_per_metre)
        assert ("speed" if name == "refused by the planner" else "leg overreach") in reasons[0]
    else:  # every check that ran passed, but the contact forces were not checked
        assert name == "paper setting, contacts unchecked"
        assert len(reasons) == 1 and reasons[0].startswith("not every realisability check ran")
    assert bool(reasons) != metrics.realisable


@pytest.mark.parametrize("name", ["realisable", "ankle beyond its limit", "paper setting, contacts unchecked"])
def test_a_stored_gait_is_served_with_the_message_the_optimiser_sent(name, tmp_path):
    metrics = scored(name)
    gait, settings = GAITS[name]
    with PatternStore(tmp_path / "patterns.sqlite", MODEL.fingerprint) as store:
        stored = store.get_by_id(store.put(walking_pattern(gait, metrics, MODEL, settings, GAConfig(), 0)))
    assert stored.metrics == pattern_metrics(metrics)
    assert metrics_message(stored.metrics, stored.provenance.double_support_split) == metrics_to_message(metrics)


def test_the_record_round_trips_and_an_old_record_keeps_its_json():
    metrics = scored("ankle beyond its limit")
    record = pattern_metrics(metrics)
    assert PatternMetrics.from_dict(record.to_dict()) == record
    assert record.to_dict()["constraints"] == "realisable"
    assert record.to_dict()["net_work_per_metre"] == metrics.net_work_per_metre
    # A record stored before the absolute energy, net work and constraints were kept: the same
    # JSON back (its checksum holds), the message's defaults for the missing fields.
    old = {key: value for key, value in record.to_dict().items()
           if key not in ("energy_per_metre_absolute", "net_work_per_metre", "constraints")}
    assert PatternMetrics.from_dict(old).to_dict() == old
    message = metrics_message(PatternMetrics.from_dict(old), "constrained")
    assert (message.energy_per_metre_absolute, message.net_work_per_metre, message.constraints) == (0.0, 0.0, "")
    assert message.energy_per_metre == metrics.energy_per_metre
    never_checked = dataclasses.replace(PatternMetrics.from_dict(old), checks=(), realisable=False)
    assert never_checked.realisability_reasons[0].startswith("never checked for realisability")
