"""The suite's named string choices: members are the wire strings, plain strings are read
back as members, and a bad value is refused naming the parameter and every allowed value."""

from __future__ import annotations

import json
import sqlite3

import pytest

from heeltoe_patterns.pattern_store import OBJECTIVES, Objective
from heeltoe_ros.choices import choice_list, parse_choice


def test_a_member_is_its_string_on_every_wire():
    # The strings ROS parameters, messages, the SQLite store and JSON files carried before the enum.
    assert [str(o) for o in OBJECTIVES] == ["min_energy", "max_stability"]
    assert json.dumps({"objective": Objective.MAX_STABILITY}) == '{"objective": "max_stability"}'
    with sqlite3.connect(":memory:") as connection:
        (stored, kind), = connection.execute("SELECT ?, typeof(?)", (Objective.MIN_ENERGY, Objective.MIN_ENERGY))
    assert (stored, kind) == ("min_energy", "text") and type(stored) is str
    assert f"{Objective.MIN_ENERGY}" == "min_energy"


def test_a_plain_string_is_read_as_its_member():
    assert parse_choice(Objective, "max_stability", "objective") is Objective.MAX_STABILITY


@pytest.mark.parametrize("value", ["MIN_ENERGY", "", None, 1, "pareto"])
def test_a_bad_value_is_refused_with_the_allowed_values(value):
    with pytest.raises(ValueError) as raised:
        parse_choice(Objective, value, "objective")
    assert str(raised.value) == f"objective must be one of 'min_energy', 'max_stability', got {value!r}"
    assert choice_list(Objective) == "'min_energy', 'max_stability'"


def test_settings_holding_members_repr_as_with_plain_strings():
    """A GA checkpoint's identity is the repr of its settings (optimisation.problem_key): members
    and the plain strings a goal carries give the one repr the strings gave before the enums."""
    from heeltoe_dynamics.contacts import Split
    from heeltoe_optimizer.evaluation import Constraints, EvaluationSettings
    from heeltoe_optimizer.objectives import EnergyMeasure

    members = EvaluationSettings(objective=Objective.MAX_STABILITY, split=Split.PSEUDOINVERSE,
                                 constraints=Constraints.PAPER, energy_measure=EnergyMeasure.ABSOLUTE)
    strings = EvaluationSettings(objective="max_stability", split="pseudoinverse", constraints="paper",
                                 energy_measure="absolute")
    assert repr(members) == repr(strings)
    assert repr(members).startswith("EvaluationSettings(objective='max_stability', energy_measure='absolute', "
                                    "split='pseudoinverse', friction_coefficient=0.6, constraints='paper', ")
    assert strings.split is Split.PSEUDOINVERSE and strings.objective is Objective.MAX_STABILITY


def test_the_later_choices_keep_the_strings_their_wires_carried():
    """The physics-check policy, the server's controller output, the front selections and the GA's
    stop reasons, once tuples and Literals of strings: the same strings, in the same order, and the
    parameters declare exactly them as their choices."""
    from heeltoe_optimizer.genetic import StopReason
    from heeltoe_optimizer.optimum_pattern import PhysicsCheck
    from heeltoe_optimizer.ros import optimizer_node
    from heeltoe_patterns.pattern_store import FRONT_SELECTIONS, FrontSelection
    from heeltoe_patterns.ros import pattern_server_node

    assert list(PhysicsCheck) == ["all", "optima", "none"]
    assert list(pattern_server_node.ControllerOutput) == ["none", "once", "stream"]
    assert list(FRONT_SELECTIONS) == list(FrontSelection) == ["least_energy", "largest_margin"]
    assert list(StopReason) == ["converged", "max_generations", "cancelled"]
    declared = {spec.name: spec.choices for spec in (*optimizer_node.PARAMETERS, *pattern_server_node.PARAMETERS)}
    assert declared["physics_check"] == tuple(PhysicsCheck)
    assert declared["controller_output"] == tuple(pattern_server_node.ControllerOutput)
    assert json.dumps({"stop_reason": StopReason.MAX_GENERATIONS}) == '{"stop_reason": "max_generations"}'
