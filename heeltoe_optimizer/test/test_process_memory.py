"""An evaluating process that keeps its freed heap memory faults no pages in per evaluation."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from heeltoe_ros.process_memory import retain_freed_memory

_CHILD = """
import json, resource
from heeltoe_optimizer.evaluation import EvaluationSettings, cached_model, evaluate_gait
from heeltoe_ros.process_memory import retain_freed_memory
from heeltoe_optimizer.search_space import TABLE3_GENOME, decode

settings = EvaluationSettings()
model = cached_model(None)
params = decode(TABLE3_GENOME, 1.0 / 3.6, model, settings.base)

def faults_per_evaluation(count=10):
    evaluate_gait(params, model, settings)  # warm-up: kernels loaded, the heap at its peak
    start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(count):
        metrics = evaluate_gait(params, model, settings)
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start) / count, metrics.fitness(settings.objective)

default, default_fitness = faults_per_evaluation()
accepted = retain_freed_memory()
retained, retained_fitness = faults_per_evaluation()
print(json.dumps([default, retained, accepted, default_fitness == retained_fitness]))
"""


def test_retained_memory_leaves_an_evaluation_without_page_faults():
    if not retain_freed_memory():
        pytest.skip("malloc here is not glibc's: nothing to tune")
    # A fresh process, so the malloc defaults really are in force for the first measurement.
    result = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, timeout=300, check=True)
    default, retained, accepted, same_fitness = json.loads(result.stdout.strip().splitlines()[-1])
    assert accepted and same_fitness
    # glibc's defaults trim and re-map the evaluation's arrays every time (hundreds of faults
    # measured on this machine); kept memory is reused, so no page needs faulting in.
    assert retained <= 1.0 < default, (default, retained)
