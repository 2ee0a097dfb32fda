"""The figures CLI writes Fig. 7-9 PNGs."""

from __future__ import annotations

import pytest

from heeltoe_dynamics.figures import main


@pytest.mark.slow  # draws three figures
def test_figures_cli_writes_three_pngs(tmp_path, capsys) -> None:
    assert main(["--speed-kmh", "1.0", "--split", "constrained", "--output-dir", str(tmp_path)]) == 0
    written = sorted(path.name for path in tmp_path.glob("*.png"))
    assert written == [f"{name}_1kmh_constrained.png" for name in ("fig7_torques", "fig8_reactions", "fig9_zmp")]
    assert all((tmp_path / name).read_bytes().startswith(b"\x89PNG") for name in written)
    assert "samples violate" in capsys.readouterr().out
