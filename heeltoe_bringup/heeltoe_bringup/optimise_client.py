"""Send one OptimizeGait goal per speed and objective to a running suite, one after the other.

    heeltoe_optimise --speeds-kmh "0.5 1 1.5" [--objectives min_energy] [--population 16]
                     [--generations 6] [--seed 1] [--split pseudoinverse]

What the launch file's ``speeds_kmh`` argument starts (speeds are goal fields, not node
parameters); the goals and their progress lines are the main job's
(``heeltoe_bringup.optimisation_goals.optimise``).  Exit status 0 when every goal succeeded, 1
otherwise, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from heeltoe_dynamics.contacts import SPLITS, Split
from heeltoe_patterns.pattern_store import OBJECTIVES, Objective


def speeds_in_kmh(texts: list[str]) -> tuple[float, ...]:
    """Speeds from words separated by spaces or commas, as one launch argument or several."""
    words = [word for text in texts for word in re.split(r"[\s,]+", text.strip()) if word]
    speeds = tuple(float(word) for word in words)
    if not speeds or not all(0.0 < speed < 100.0 for speed in speeds):
        raise ValueError(f"speeds must be positive km/h below 100, got {' '.join(words) or 'none'}")
    return speeds


def main(argv: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args

    from heeltoe_bringup.optimisation_goals import optimise
    from heeltoe_bringup.run_settings import RunSettings
    from heeltoe_optimizer.ros.service_client import ServiceCallError
    from heeltoe_ros.node_main import background_node

    arguments = remove_ros_args(sys.argv if argv is None else ["heeltoe_optimise", *argv])[1:]
    parser = argparse.ArgumentParser(prog="heeltoe_optimise", description=__doc__.splitlines()[0])
    parser.add_argument("--speeds-kmh", nargs="+", required=True, help="walking speeds, km/h")
    parser.add_argument("--objectives", nargs="+", type=Objective, choices=OBJECTIVES, default=list(OBJECTIVES))
    parser.add_argument("--population", type=int, default=RunSettings.population_size)
    parser.add_argument("--generations", type=int, default=RunSettings.max_generations)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--split", type=Split, choices=SPLITS, default=Split.PSEUDOINVERSE)
    options = parser.parse_args(arguments)
    try:
        speeds = speeds_in_kmh(options.speeds_kmh)
    except ValueError as error:
        parser.error(str(error))
    settings = RunSettings(output=Path("."), speeds=tuple(v / 3.6 for v in speeds),
                           objectives=tuple(options.objectives), population_size=options.population,
                           max_generations=options.generations, seed=options.seed,
                           double_support_split=options.split)
    try:
        with background_node("heeltoe_optimise_client", sys.argv if argv is None else None) as (node, _):
            summaries = optimise(node, settings)
    except (ServiceCallError, RuntimeError, TimeoutError) as error:
        print(f"heeltoe_optimise: {error}", flush=True)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0 if all(summary["success"] for summary in summaries) else 1


if __name__ == "__main__":
    raise SystemExit(main())
