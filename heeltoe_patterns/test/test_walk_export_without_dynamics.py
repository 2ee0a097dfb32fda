"""pattern_io on a robot computer with heeltoe_patterns but without heeltoe_dynamics: a walk
export (which needs the torques) fails with pattern_io's own error, before writing anything."""

import sys

import pytest

from heeltoe_patterns.pattern_io import PatternIOError, export_walk


def test_a_walk_export_without_the_dynamics_package_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "heeltoe_dynamics.dynamics", None)  # its import now fails
    csv_path, json_path = tmp_path / "walk.csv", tmp_path / "walk.json"
    with pytest.raises(PatternIOError, match="needs heeltoe_dynamics"):
        export_walk(None, 1, csv_path, json_path, None)
    assert list(tmp_path.iterdir()) == []
