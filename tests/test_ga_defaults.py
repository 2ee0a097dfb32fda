"""The GA's default size has one home, heeltoe_optimizer.genetic; the optimiser node's YAML
(which a ROS node's defaults must be) states the same numbers, and so do the Pareto search,
the studies and the main job's --paper."""

from __future__ import annotations

from pathlib import Path

import yaml

from heeltoe_bringup.main_job import parse_arguments
from heeltoe_optimizer.genetic import DEFAULT_MAX_GENERATIONS, PAPER_POPULATION_SIZE, GAConfig
from heeltoe_optimizer.pareto import ParetoConfig
from heeltoe_optimizer.reproduction.studies import DEFAULT_GA

NODE_DEFAULTS = Path(__file__).resolve().parents[1] / "heeltoe_optimizer" / "config" / "optimizer.yaml"


def test_every_ga_default_is_genetics():
    assert (PAPER_POPULATION_SIZE, DEFAULT_MAX_GENERATIONS) == (100, 100)  # Eq. 19; the sweep's cap
    node = yaml.safe_load(NODE_DEFAULTS.read_text())["/**"]["ros__parameters"]
    for config in (GAConfig(), ParetoConfig(), DEFAULT_GA, node):
        get = config.get if isinstance(config, dict) else lambda name, c=config: getattr(c, name)
        assert (get("population_size"), get("max_generations")) == (PAPER_POPULATION_SIZE, DEFAULT_MAX_GENERATIONS)
    paper = parse_arguments(["--paper"])
    assert (paper.population_size, paper.max_generations) == (PAPER_POPULATION_SIZE, DEFAULT_MAX_GENERATIONS)
