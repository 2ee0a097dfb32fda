"""The test session's warm-up of the generated dynamics code, cold caches spread over the cores.

On a fresh clone the warm-up derives three models in sympy (kinematics, Lagrange, Kane),
generates their modules and the two fused ``evaluation_<method>`` modules, and numba
compiles every kernel a test calls.  Done in one process that is minutes of one core while
the others idle.  ``warm_up`` instead runs the ``TASKS`` in a pool of worker processes, each
task started once the tasks it needs are done, the longest chains first; each task derives
or compiles something no other task does, so no work is repeated (every cache file is
written atomically, by numba as by ``codegen``).  Then every task runs once more, in order,
in the calling process, which loads what the workers wrote into it (on one core, or with
``parallel`` False, that pass is the whole warm-up).  With the generated modules already
cached the pool is not started: that pass alone takes about 2 s.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from functools import cache

WORKERS_ENV_VAR = "HEELTOE_WARM_UP_WORKERS"
"""Number of warm-up processes; default the machine's cores, at most two (the longest chain,
Lagrange's derivation and compilation, is about half of the work)."""


@cache
def _motion():
    """The shipped robot and one cycle of its default gait by the numpy planner (no numba):
    inputs for every kernel."""
    from heeltoe_planner.gait import plan_cycle
    from heeltoe_planner.gait_parameters import GaitParameters
    from heeltoe_planner.robot_model import load_robot_model

    model = load_robot_model()
    return model, plan_cycle(GaitParameters(sample_rate=50.0), model)


def _generate(module: str) -> None:
    """Derive and write generated module ``module`` (no compilation: numba compiles on first call)."""
    from heeltoe_dynamics.codegen import load_generated

    load_generated(module)


def _compile_kinematics() -> None:
    from heeltoe_dynamics import rigid_body

    model, cycle = _motion()
    rigid_body.contact_kinematics(model, cycle.q, cycle.qd)
    rigid_body.link_kinematics(model, cycle.q, cycle.qd, cycle.qdd)


def _compile_dynamics(name: str) -> None:
    from heeltoe_dynamics import rigid_body
    from heeltoe_dynamics.parameters import Method

    model, cycle = _motion()
    method = Method(name)
    rigid_body.inverse_dynamics(model, cycle.q, cycle.qd, cycle.qdd, method)
    rigid_body.mass_matrix(model, cycle.q, method)
    rigid_body.bias_forces(model, cycle.q, cycle.qd, method)
    rigid_body.gravity_forces(model, cycle.q, method)


def _compile_evaluation(name: str) -> None:
    from heeltoe_dynamics import rigid_body
    from heeltoe_dynamics.parameters import Method

    model, cycle = _motion()
    rigid_body.motion_terms(model, cycle.q, cycle.qd, cycle.qdd, Method(name))


def _compile_planner() -> None:
    from heeltoe_dynamics import compiled_planning

    compiled_planning.warm_up(_motion()[0])


def _compile_contacts() -> None:
    """The contact splits' kernels and the ZMP and support kernels, through Kane's fused pass
    (the same argument types as Lagrange's, so the same specialisations), with and without
    the second step mirrored (``mirror_steps``' kernels)."""
    from heeltoe_dynamics.contacts import Split
    from heeltoe_dynamics.dynamics import compute_dynamics
    from heeltoe_dynamics.parameters import Method

    _, cycle = _motion()
    for split in (Split.PSEUDOINVERSE, Split.CONSTRAINED):
        for mirror_steps in (False, True):
            compute_dynamics(cycle, split=split, method=Method.KANE, mirror_steps=mirror_steps)


def _compile_checks() -> None:
    """The realisability checks' kernel, through one evaluation of the optimiser."""
    from heeltoe_optimizer.evaluation import EvaluationSettings, GaitFitness

    GaitFitness(1.0 / 3.6, EvaluationSettings()).warm_up()


@dataclass(frozen=True)
class Task:
    """One piece of the warm-up: ``run(*arguments)`` in a worker, after the tasks ``needs``."""

    name: str
    run: Callable[..., None]
    arguments: tuple[object, ...] = ()
    needs: tuple[str, ...] = ()


TASKS = (  # in order of priority: the head of the longest chain first
    Task("generate dynamics_lagrange", _generate, ("dynamics_lagrange",)),
    Task("generate kinematics", _generate, ("kinematics",)),
    Task("generate dynamics_kane", _generate, ("dynamics_kane",)),
    Task("compile evaluation_lagrange", _compile_evaluation, ("lagrange",),
         ("generate kinematics", "generate dynamics_lagrange")),
    Task("compile dynamics_lagrange", _compile_dynamics, ("lagrange",), ("generate dynamics_lagrange",)),
    Task("compile evaluation_kane", _compile_evaluation, ("kane",), ("generate kinematics", "generate dynamics_kane")),
    Task("compile contacts", _compile_contacts, (), ("compile evaluation_kane",)),
    Task("compile dynamics_kane", _compile_dynamics, ("kane",), ("generate dynamics_kane",)),
    Task("compile kinematics", _compile_kinematics, (), ("generate kinematics",)),
    Task("compile planner", _compile_planner),
    Task("compile checks", _compile_checks, (),
         ("compile planner", "compile evaluation_lagrange", "compile contacts")),
)
"""What the session's warm-up compiles, as independent tasks; each kernel in one task."""


def warm_up_workers() -> int:
    """$HEELTOE_WARM_UP_WORKERS, else the machine's cores (at most two)."""
    configured = os.environ.get(WORKERS_ENV_VAR)
    if configured:
        return max(1, int(configured))
    return min(2, os.cpu_count() or 1)


def generated_code_cached() -> bool:
    """Whether every generated module of the current derivation code is in the cache."""
    from heeltoe_dynamics.codegen import GENERATED_MODULES, generated_module_path

    return all(generated_module_path(module).exists() for module in GENERATED_MODULES)


def _timed(run: Callable[..., None], *arguments: object) -> tuple[float, float]:
    """``run(*arguments)``; the CPU and wall seconds it took in its process."""
    cpu, wall = time.process_time(), time.perf_counter()
    run(*arguments)
    return time.process_time() - cpu, time.perf_counter() - wall


def run_tasks(workers: int) -> dict[str, tuple[float, float]]:
    """Run ``TASKS`` in ``workers`` spawned processes, each as soon as its needs are done and a
    process is free, earliest in ``TASKS`` first; the first task's error is raised.  Returns
    each task's CPU and wall seconds in its process."""
    pending = list(TASKS)
    done: dict[str, tuple[float, float]] = {}
    running: dict[Future[tuple[float, float]], Task] = {}
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        while pending or running:
            for task in [task for task in pending if set(task.needs) <= done.keys()][: workers - len(running)]:
                pending.remove(task)
                running[pool.submit(_timed, task.run, *task.arguments)] = task
            if not running:
                raise RuntimeError(f"warm-up tasks wait for tasks that do not exist: {[t.name for t in pending]}")
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                done[running.pop(future).name] = future.result()
    return done


def warm_up(parallel: bool = True) -> dict[str, tuple[float, float]]:
    """Fill cold caches with ``run_tasks`` if ``parallel`` and there is more than one core, then
    run every task in this process, in order (loading what the workers wrote; compiling it here
    when they did not run).  The caller should not have imported ``heeltoe_dynamics.contacts``
    yet: the kernels declared with a signature compile when their module is imported, so they
    would compile in the caller too.  Returns ``run_tasks``' times (empty when the pool was not
    started)."""
    workers = warm_up_workers()
    timings = run_tasks(workers) if parallel and workers > 1 and not generated_code_cached() else {}
    for task in TASKS:
        task.run(*task.arguments)
    return timings
