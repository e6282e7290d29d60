"""The paper-literal benchmark peer (box integral in every transfer thread) gives the engine's step."""
import numpy as np
import pytest
import random_cases

from benchmarks.bench import step_only
from warpfrs.engine import Engine


@pytest.mark.parametrize("case", range(4))
def test_literal_step_matches_reference(device, case):
    rng = np.random.default_rng(4000 + case)
    problem, (p_ref, _, _, q_ref) = random_cases.draw(rng, mapping=["split", "nearest"][case % 2], initial="normal")
    engine = Engine(problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, device)
    wp = engine.wp
    p0 = wp.array(p_ref[0].astype(np.float32), dtype=wp.float32, device=device)
    q0 = wp.array(q_ref[0].astype(np.float32), dtype=wp.float32, device=device)
    for kernel in ("literal", "scatter"):
        got = step_only(engine, kernel, p0, q0, mixture=problem.model)().numpy()
        np.testing.assert_allclose(got, p_ref[1], atol=2e-6)
