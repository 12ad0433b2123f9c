"""Model: prediction matrices against step-by-step simulation of the discrete model."""

import numpy as np
import pytest

from pcmpc.config import ModelConfig
from pcmpc.model import discrete_matrices, prediction_matrices, simulate


@pytest.mark.parametrize("model", [ModelConfig(), ModelConfig(velocity_gain=0.8, time_constant_s=0.3, sample_time_s=0.05)])
def test_prediction_matrices_match_stepwise_simulation(model):
    rng = np.random.default_rng(1)
    n = 25
    a, b = discrete_matrices(model)
    pred = prediction_matrices(model, n)
    for _ in range(5):
        v0 = rng.normal(size=3)
        u = rng.uniform(-1, 1, size=(n, 3))
        x = np.concatenate([np.zeros(3), v0])
        states = []
        for k in range(n):  # x_{k+1} = A x_k + B u_k, independent of simulate()
            x = a @ x + b @ u[k]
            states.append(x)
        states = np.array(states)
        # Same arithmetic up to reassociation: agreement to ~1e-14 relative; 1e-12 absolute
        # leaves margin for n = 25 accumulated roundings on O(1) values.
        np.testing.assert_allclose(pred.positions(v0, u), states[:, :3], atol=1e-12)
        np.testing.assert_allclose(pred.velocities(v0, u), states[:, 3:], atol=1e-12)
        p, v = simulate(model, v0, u)
        np.testing.assert_allclose(p[1:], states[:, :3], atol=1e-12)
        np.testing.assert_allclose(v[1:], states[:, 3:], atol=1e-12)


def test_continuous_limit_first_order_step_response():
    # With a small step, Euler approaches v(t) = K u (1 - exp(-t / tau)): error O(T_s / tau).
    model = ModelConfig(velocity_gain=1.0, time_constant_s=0.5, sample_time_s=0.001)
    n = 1000
    _, v = simulate(model, np.zeros(3), np.ones((n, 3)))
    t = 0.001 * np.arange(n + 1)
    exact = 1.0 - np.exp(-t / 0.5)
    # Local Euler error per unit time ~ (T_s / 2 tau) * max|v'| tau = 1e-3: bound 2e-3.
    assert np.max(np.abs(v[:, 0] - exact)) < 2e-3


def test_first_position_does_not_depend_on_inputs():
    pred = prediction_matrices(ModelConfig(), 10)
    # p_1 = p_0 + T_s v_0: the first row of the input map is zero (why j = 1 is unconstrained).
    assert np.all(pred.position_from_inputs[0] == 0.0)
    assert pred.position_from_velocity[0] == pytest.approx(0.1)
    assert np.all(np.diag(pred.velocity_from_inputs) == pytest.approx(0.2))
