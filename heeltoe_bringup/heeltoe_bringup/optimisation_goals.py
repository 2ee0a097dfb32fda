"""The main job's optimiser client: one OptimizeGait goal per (speed, objective), and one Pareto front per speed."""

from __future__ import annotations

import time

from heeltoe_bringup.pattern_checks import physical_check
from heeltoe_bringup.run_settings import SERVICE_WAIT, RunSettings, say


def optimise(client_node, settings: RunSettings) -> list[dict]:
    """One OptimizeGait goal per (speed, objective); prints progress; returns one summary per goal."""
    from heeltoe_msgs.action import OptimizeGait
    from heeltoe_optimizer.ros.service_client import OptimizeGaitClient

    action = OptimizeGaitClient(client_node)
    summaries = []
    runs = [(speed, objective) for speed in settings.speeds for objective in settings.objectives]
    started = time.monotonic()
    for index, (speed, objective) in enumerate(runs, 1):
        label = f"{objective:13s} {3.6 * speed:4.2f} km/h ({index}/{len(runs)})"

        def progress(message, label=label) -> None:
            feedback = message.feedback
            unit = "J/m" if "energy" in label else "(-mm)"
            say(f"  {label}: generation {feedback.generation:3d}/{settings.max_generations}  best "
                f"{feedback.best_fitness:10.2f} {unit}  mean {feedback.mean_fitness:12.4g}  "
                f"{feedback.evaluations_per_second:6.1f} evaluations/s")

        goal = OptimizeGait.Goal(speed=speed, objective=objective, population_size=settings.population_size,
                                 max_generations=settings.max_generations, crossover_probability=-1.0,
                                 mutation_probability=-1.0, seed=settings.seed,
                                 double_support_split=settings.double_support_split)
        handle = action.send(goal, progress, timeout=SERVICE_WAIT)
        response = action.result(handle, 3600)
        result = response.result
        metrics = result.best.metrics
        first = result.first_realisable_generation
        say(f"{label}: {'done' if result.success else 'FAILED'} after {result.generations} generations: "
            f"{metrics.energy_per_metre:.2f} J/m, margin {1000 * metrics.stability_margin:.1f} mm, "
            + (f"realisable (first realisable gait in generation {first})" if metrics.realisable else
               "NOT REALISABLE: " + "; ".join(metrics.realisability_reasons)) + f" ({result.message})")
        summaries.append({"objective": objective, "speed": speed, "success": result.success,
                          "message": result.message, "generations": result.generations,
                          "energy_per_metre": metrics.energy_per_metre,
                          "stability_margin_mm": 1000 * metrics.stability_margin, "feasible": metrics.feasible,
                          "realisable": metrics.realisable, "first_realisable_generation": first,
                          "realisability_reasons": list(metrics.realisability_reasons),
                          "parameters": {name: getattr(result.best.parameters, name)
                                         for name in ("step_length", "q_ff", "q_fb", "q_fm", "x_ed", "x_sd",
                                                      "hip_height_min", "hip_height_max")},
                          "physical": physical_check(result.best.parameters, objective)})
    say(f"optimisation finished in {time.monotonic() - started:.0f} s")
    action.destroy()
    return summaries


def optimise_fronts(client_node, settings: RunSettings) -> list[dict]:
    """One "pareto" OptimizeGait goal per speed (NSGA-II, stored as a front by the optimiser);
    prints hypervolume and front size per generation; returns one summary per goal."""
    from heeltoe_msgs.action import OptimizeGait
    from heeltoe_optimizer.ros.service_client import OptimizeGaitClient

    action = OptimizeGaitClient(client_node)
    summaries = []
    started = time.monotonic()
    for index, speed in enumerate(settings.speeds, 1):
        label = f"front {3.6 * speed:4.2f} km/h ({index}/{len(settings.speeds)})"

        def progress(message, label=label) -> None:
            feedback = message.feedback
            say(f"  {label}: generation {feedback.generation:3d}/{settings.front_generations}  hypervolume "
                f"{1000 * feedback.hypervolume:10.0f} J/m x mm  members {feedback.front_size:3d}  "
                f"{feedback.evaluations_per_second:6.1f} evaluations/s")

        goal = OptimizeGait.Goal(speed=speed, objective="pareto", population_size=settings.front_population,
                                 max_generations=settings.front_generations, crossover_probability=-1.0,
                                 mutation_probability=-1.0, seed=settings.seed,
                                 double_support_split=settings.double_support_split)
        goal_started = time.monotonic()
        result = action.result(action.send(goal, progress, timeout=SERVICE_WAIT), 3600).result
        say(f"{label}: {'done' if result.success else 'FAILED'} after {result.generations} generations: "
            f"{len(result.front)} members ({result.message})")
        summaries.append({"speed": speed, "success": result.success, "message": result.message,
                          "generations": result.generations, "members": len(result.front),
                          "wall_time_s": time.monotonic() - goal_started})
    say(f"fronts finished in {time.monotonic() - started:.0f} s")
    action.destroy()
    return summaries
