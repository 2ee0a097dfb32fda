"""Full evaluations (plan + dynamics + objectives + penalties) and the GA on real gaits."""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest

from heeltoe_optimizer.evaluation import (
    EvaluationSettings,
    GaitFitness,
    evaluate_gait,
    evaluate_genome,
)
from heeltoe_optimizer.evaluators import PoolEvaluator, SerialEvaluator
from heeltoe_optimizer.genetic import CheckpointError, GAConfig, run_ga
from heeltoe_optimizer.optimisation import RunOptions, optimise_gait
from heeltoe_optimizer.penalties import PENALTY_OFFSET, PLANNING_OFFSET
from heeltoe_optimizer.realisability import INFEASIBLE_OFFSET, RealisabilityLimits
from heeltoe_optimizer.search_space import TABLE5_BOUNDS, repair_hip_order
from heeltoe_planner.gait_parameters import GaitParameters
from heeltoe_planner.robot_model import load_robot_model

MODEL = load_robot_model()
SPEED = 1.0 / 3.6  # m/s
DEG = math.radians
TABLE3_GENOME = (0.4, 0.15, 0.1, 0.87, 0.9, DEG(10), DEG(10), 0.0)
UNREACHABLE_GENOME = (0.25, 0.0, 0.1, 0.97, 0.97, DEG(10), DEG(10), 0.0)


@pytest.fixture(scope="module")
def table3_metrics():
    return evaluate_genome(TABLE3_GENOME, SPEED, EvaluationSettings())


def test_table3_gait_is_feasible_and_its_energies_are_consistent(table3_metrics):
    metrics = table3_metrics
    assert metrics.feasible and metrics.realisable and metrics.reasons == []
    assert 0.0 < metrics.energy_per_metre <= metrics.energy_per_metre_absolute
    # Periodic gait, contacts that do not slide: the net joint work is (nearly) zero.
    assert abs(metrics.net_work_per_metre) < 1e-3 * metrics.energy_per_metre
    # |P| = 2 P+ - P, so the absolute measure is twice the positive one less the net work.
    assert metrics.energy_per_metre_absolute == pytest.approx(
        2.0 * metrics.energy_per_metre - metrics.net_work_per_metre, rel=1e-12
    )
    assert 0.0 < metrics.stability_margin_mm < 200.0
    assert metrics.peak_torque.shape == metrics.peak_power.shape == (6,)
    assert np.all(metrics.peak_power > 0.0) and np.all(metrics.peak_torque > 0.0)
    assert metrics.double_support_split == "constrained"


def test_fitness_is_the_chosen_objective_for_a_feasible_gait(table3_metrics):
    energy = GaitFitness(SPEED, EvaluationSettings())(list(TABLE3_GENOME))
    stability = GaitFitness(SPEED, EvaluationSettings(objective="max_stability"))(list(TABLE3_GENOME))
    absolute = GaitFitness(SPEED, EvaluationSettings(energy_measure="absolute"))(list(TABLE3_GENOME))
    assert energy == table3_metrics.energy_per_metre
    assert stability == -table3_metrics.stability_margin_mm
    assert absolute == table3_metrics.energy_per_metre_absolute


def test_unplannable_gait_becomes_a_penalty_not_an_exception():
    metrics = evaluate_genome(UNREACHABLE_GENOME, SPEED, EvaluationSettings())
    assert not metrics.feasible
    assert metrics.reasons[0].startswith("inverse_kinematics: ")
    assert math.isnan(metrics.energy_per_metre) and np.all(np.isnan(metrics.peak_torque))
    assert GaitFitness(SPEED, EvaluationSettings())(list(UNREACHABLE_GENOME)) > PLANNING_OFFSET


def test_small_actuators_trigger_the_power_penalty(table3_metrics):
    settings = EvaluationSettings(limits=RealisabilityLimits(power_limit=20.0))
    metrics = evaluate_genome(TABLE3_GENOME, SPEED, settings)
    assert [v.kind for v in metrics.violations] == ["power_limit"]
    excess = float(metrics.peak_power.max()) - 20.0
    assert metrics.violations[0].amount == pytest.approx(excess)
    # Realisable setting: feasibility first, ranked by the normalised violation (100 W = 1).
    assert metrics.fitness("min_energy") == pytest.approx(INFEASIBLE_OFFSET + 1e4 * excess / 100.0)
    # The paper's setting: the objective plus the graded penalty.
    paper = evaluate_genome(TABLE3_GENOME, SPEED, dataclasses.replace(settings, constraints="paper",
                                                                      split="pseudoinverse"))
    assert [v.kind for v in paper.violations] == ["power_limit"]
    paper_excess = float(paper.peak_power.max()) - 20.0
    assert paper.fitness("min_energy") == pytest.approx(paper.energy_per_metre + PENALTY_OFFSET + 1e3 * paper_excess)


def test_constrained_split_without_friction_has_no_feasible_contact_forces():
    feasible = evaluate_genome(TABLE3_GENOME, SPEED, EvaluationSettings(split="constrained"))
    assert feasible.feasible and feasible.double_support_split == "constrained"
    slippery = EvaluationSettings(split="constrained", friction_coefficient=0.05)
    metrics = evaluate_genome(TABLE3_GENOME, SPEED, slippery)
    assert [v.kind for v in metrics.violations] == ["contact_forces"]
    assert 0.0 < metrics.violations[0].amount <= 1.0
    assert "friction" in metrics.reasons[0]


def test_evaluate_gait_takes_parameters_directly(table3_metrics):
    params = GaitParameters.table3(MODEL, SPEED, 0.4)
    metrics = evaluate_gait(params, MODEL, EvaluationSettings())
    assert metrics.energy_per_metre == pytest.approx(table3_metrics.energy_per_metre, rel=1e-12)
    knee_settings = EvaluationSettings(limits=RealisabilityLimits(knee_min_angle=DEG(40)))
    assert [v.kind for v in evaluate_gait(params, MODEL, knee_settings).violations] == ["knee_singularity"]
    dug = dataclasses.replace(params, swing_height=0.01, q_fm=DEG(15))
    assert [v.kind for v in evaluate_gait(dug, MODEL, EvaluationSettings()).violations] == [
        "foot_below_ground"
    ]


def test_genomes_decode_to_their_gaits_and_fitness_crosses_process_boundaries(table3_metrics):
    batch = [evaluate_genome(genome, SPEED, EvaluationSettings()) for genome in (UNREACHABLE_GENOME, TABLE3_GENOME)]
    assert [m.feasible for m in batch] == [False, True]
    assert batch[1].energy_per_metre == table3_metrics.energy_per_metre
    fitness = GaitFitness(SPEED, EvaluationSettings(objective="max_stability"))
    assert pickle.loads(pickle.dumps(fitness))(list(TABLE3_GENOME)) == fitness(list(TABLE3_GENOME))


@pytest.mark.slow  # starts a process pool
def test_ga_on_real_gaits_is_the_same_serial_and_pooled():
    fitness = GaitFitness(SPEED, EvaluationSettings())
    config = GAConfig(population_size=12, max_generations=2)
    serial = run_ga(SerialEvaluator(fitness), TABLE5_BOUNDS, config, seed=8,
                    repair=repair_hip_order, progress=False)
    with PoolEvaluator(fitness, processes=2) as pool:
        pooled = run_ga(pool, TABLE5_BOUNDS, config, seed=8, repair=repair_hip_order, progress=False)
    assert serial.best_individual == pooled.best_individual
    assert [r.best_fitness for r in serial.history] == [r.best_fitness for r in pooled.history]
    best = list(serial.best_individual)
    assert best[3] <= best[4]
    assert serial.best_fitness == fitness(best)


def test_optimise_gait_returns_the_best_gait_evaluated_and_resumes(tmp_path):
    config = GAConfig(population_size=10, max_generations=2)
    options = RunOptions(processes=1, checkpoint_path=tmp_path / "ga.json", progress=False)
    optimum = optimise_gait(SPEED, EvaluationSettings(), config, seed=3, options=options)
    assert optimum.parameters.speed == SPEED
    assert optimum.metrics.fitness("min_energy") == optimum.result.best_fitness
    again = optimise_gait(SPEED, EvaluationSettings(), config, seed=3, options=options)
    assert again.result.resumed_from == 2 and again.result.best_individual == optimum.result.best_individual
    with pytest.raises(CheckpointError):  # the checkpoint of another speed is not reused
        optimise_gait(2 * SPEED, EvaluationSettings(), config, seed=3, options=options)
