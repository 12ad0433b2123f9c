"""Configuration: paper defaults, validation messages, YAML round trip."""

import numpy as np
import pytest

from pcmpc.config import (
    ControllerConfig,
    InnerDirection,
    InnerSolver,
    InputLimits,
    ModelConfig,
    OuterMethod,
    SafetyConfig,
    SolverConfig,
    WeightsConfig,
    load_config,
    save_config,
)


def test_defaults_are_the_papers_values():
    cfg = ControllerConfig()
    # SPEC.md, "Parameters used in the paper (section VI)".
    assert np.array_equal(np.diag(cfg.weights.state_matrix), [2, 2, 2, 8, 8, 8])
    assert np.array_equal(cfg.weights.state_matrix, np.diag([2, 2, 2, 8, 8, 8]))
    assert np.array_equal(cfg.weights.input_matrix, np.eye(3))
    assert np.array_equal(cfg.weights.input_rate_matrix, 20 * np.eye(3))
    assert cfg.limits.lower_mps == (-1.0, -1.0, -1.0) and cfg.limits.upper_mps == (1.0, 1.0, 1.0)
    assert cfg.safety.distance_m == 0.7
    assert cfg.model == ModelConfig(velocity_gain=1.0, time_constant_s=0.5, sample_time_s=0.1)
    # N = 20 steps of 0.1 s = 2 s of prediction.
    assert cfg.horizon_steps * cfg.model.sample_time_s == pytest.approx(2.0)
    assert cfg.solver.method is OuterMethod.PENALTY
    assert cfg.solver.direction is InnerDirection.NEWTON
    assert cfg.solver.inner is InnerSolver.PROJECTED_NEWTON


@pytest.mark.parametrize(
    "build, field, value",
    [
        (lambda: ModelConfig(time_constant_s=-0.5), "model.time_constant_s", "-0.5"),
        (lambda: ModelConfig(time_constant_s=0.0), "model.time_constant_s", "0.0"),
        (lambda: ModelConfig(sample_time_s=float("nan")), "model.sample_time_s", "nan"),
        (lambda: ModelConfig(velocity_gain="fast"), "model.velocity_gain", "fast"),
        (lambda: ModelConfig(sample_time_s=0.6), "model.sample_time_s", "0.6"),
        (lambda: InputLimits(lower_mps=(-1, 2, -1), upper_mps=(1, 1, 1)), "limits.lower_mps[1]", "2.0"),
        (lambda: InputLimits(lower_mps=(-1, -1), upper_mps=(1, 1, 1)), "limits.lower_mps", "(2,)"),
        (lambda: InputLimits(lower_mps=(0.5, -1, -1), upper_mps=(1, 1, 1)), "limits", "0.5"),
        (lambda: WeightsConfig(state=(2, 2, 2, 8, 8, -8)), "weights.state", "-8"),
        (lambda: WeightsConfig(input=[[1, 2, 0], [2, 1, 0], [0, 0, 1]]), "weights.input", "semidefinite"),
        (lambda: WeightsConfig(input=[[1, 1, 0], [0, 1, 0], [0, 0, 1]]), "weights.input", "symmetric"),
        (lambda: WeightsConfig(input_rate=(1, 1)), "weights.input_rate", "(2,)"),
        (lambda: SafetyConfig(distance_m=-0.1), "safety.distance_m", "-0.1"),
        (lambda: SafetyConfig(moving_near_term_s=-0.5), "safety.moving_near_term_s", "-0.5"),
        (lambda: SafetyConfig(moving_near_term_s=float("nan")), "safety.moving_near_term_s", "nan"),
        (lambda: ControllerConfig(horizon_steps=0), "controller.horizon_steps", "0"),
        (lambda: ControllerConfig(horizon_steps=2.5), "controller.horizon_steps", "2.5"),
        (lambda: SolverConfig(lbfgs_memory=-1), "solver.lbfgs_memory", "-1"),
        (lambda: SolverConfig(method="newton"), "solver.method", "newton"),
        (lambda: SolverConfig(direction="bfgs"), "solver.direction", "bfgs"),
        (lambda: SolverConfig(direction=None), "solver.direction", "None"),
        (lambda: SolverConfig(inner="ipopt"), "solver.inner", "ipopt"),
        (lambda: SolverConfig(inner="projected_newton", direction="lbfgs"), "solver.direction", "lbfgs"),
        (lambda: SolverConfig(penalty_update_factor=0.5), "solver.penalty_update_factor", "0.5"),
        (lambda: SolverConfig(initial_penalty=0), "solver.initial_penalty", "0"),
        (lambda: SolverConfig(time_budget_s=float("inf")), "solver.time_budget_s", "inf"),
        (lambda: SolverConfig(max_outer_iterations=0), "solver.max_outer_iterations", "0"),
    ],
)
def test_invalid_values_name_field_and_value(build, field, value):
    with pytest.raises(ValueError) as err:
        build()
    msg = str(err.value)
    assert field in msg and value in msg, msg


def test_full_psd_matrix_accepted_and_kept():
    q = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    w = WeightsConfig(input=q)
    assert np.array_equal(w.input_matrix, q)


def test_configs_are_frozen():
    cfg = ControllerConfig()
    with pytest.raises(Exception):
        cfg.horizon_steps = 3  # type: ignore[misc]


def test_yaml_round_trip(tmp_path):
    cfg = ControllerConfig(
        horizon_steps=30,
        safety=SafetyConfig(distance_m=0.4),
        solver=SolverConfig(method="alm", inner="panoc", direction="gauss_newton", initial_penalty=10.0),
        weights=WeightsConfig(state=(1, 1, 0, 4, 4, 0)),
    )
    path = tmp_path / "c.yaml"
    save_config(cfg, path)
    assert load_config(path) == cfg


def test_yaml_partial_file_takes_defaults(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("horizon_steps: 40\nsafety: {distance_m: 0.5}\n")
    cfg = load_config(path)
    assert cfg.horizon_steps == 40 and cfg.safety.distance_m == 0.5
    assert cfg.model == ModelConfig()


@pytest.mark.parametrize(
    "text, needle",
    [
        ("horizon_steps: -3\n", "horizon_steps"),
        ("safety: {distance: 0.5}\n", "unknown key"),
        ("bogus: 1\n", "bogus"),
        ("model: [1, 2]\n", "model must be"),
        ("horizon_steps: [\n", "not valid YAML"),
    ],
)
def test_yaml_errors_name_the_file(tmp_path, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        load_config(path)
    assert str(path) in str(err.value) and needle in str(err.value)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")


def test_readme_configuration_block_is_the_default(tmp_path):
    # The README shows the defaults as YAML: keep it true.
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = text.split("```yaml\nhorizon_steps:", 1)[1].split("```", 1)[0]
    path = tmp_path / "readme.yaml"
    path.write_text("horizon_steps:" + block)
    assert load_config(path) == ControllerConfig()


@pytest.mark.parametrize(
    "changes, field, value",
    [
        (dict(min_clearance_m=0.3), "unknown_space.min_clearance_m", "0.3"),
        (dict(min_clearance_m=0.04), "unknown_space.min_clearance_m", "0.04"),
        (dict(clearance_m=0.35), "unknown_space.self_radius_m", "0.35"),
        (dict(min_clearance_m=-1.0), "unknown_space.min_clearance_m", "-1.0"),
    ],
)
def test_unknown_space_clearances_are_validated(changes, field, value):
    from pcmpc.perception.config import UnknownSpaceConfig

    with pytest.raises(ValueError) as err:
        UnknownSpaceConfig(**changes)
    assert field in str(err.value) and value in str(err.value), str(err.value)


def test_unknown_space_clearance_for_a_field_of_view():
    # clearance_m for views of at least 180 degrees; a narrower wedge's edges leave the
    # 0.3 m self disc at R sin(span / 2) from its axis: 0.95 of that, within
    # [min_clearance_m, clearance_m] (analytic values).
    import math

    from pcmpc.perception.config import UnknownSpaceConfig
    from pcmpc.perception.types import FieldOfView

    us = UnknownSpaceConfig()
    assert (us.clearance_m, us.min_clearance_m, us.self_radius_m) == (0.28, 0.15, 0.3)

    def view(deg):
        return FieldOfView(-math.radians(deg) / 2, math.radians(deg) / 2)

    assert us.clearance_for(FieldOfView.full_circle()) == 0.28
    assert us.clearance_for(view(270.0)) == 0.28
    assert us.clearance_for(view(180.0)) == 0.28
    assert us.clearance_for(view(87.0)) == pytest.approx(0.95 * 0.3 * math.sin(math.radians(43.5)), rel=1e-12)
    assert us.clearance_for(view(30.0)) == 0.15  # 0.074 below the floor
    assert UnknownSpaceConfig(self_radius_m=0.6).clearance_for(view(87.0)) == 0.28  # 0.39 above the cap
