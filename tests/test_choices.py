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
