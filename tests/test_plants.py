"""Tests of the simulated plants (pcmpc.sim.plants).

Kinematic plant: exact reproduction of the forward-Euler prediction, steady state, noise
statistics. Quadrotor plant: the compiled model against rotorpy's own code, hover start,
step response against the first-order model the NMPC assumes, actuator limits, the two
backends against each other, the inner-step choice, boundary validation.

Every tolerance says where it comes from.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcmpc.config import ModelConfig
from pcmpc.sim.plants import KinematicPlant, Plant, PlantState, QuadrotorPlant

TAU = ModelConfig().time_constant_s  # 0.5 s
TS = ModelConfig().sample_time_s  # 0.1 s
# Equivalent delay of the Hummingbird's attitude loop under SE3Control: critically damped
# (kd_att = 2 sqrt(kp_att)) with w_n = sqrt(kp_att) = sqrt(544) = 23.3 rad/s, delay
# 2 zeta / w_n = 0.086 s, plus the rotor time constant 0.005 s.
ATTITUDE_DELAY_S = 2.0 / math.sqrt(544.0) + 0.005


def euler_closed_form(model: ModelConfig, p0, v0, u, k):
    """Forward Euler of p' = v, v' = (K u - v)/tau after k steps of T_s, constant u.

    With a = 1 - T_s/tau:  v_k = K u + a^k (v0 - K u),
    p_k = p0 + T_s sum_{i<k} v_i = p0 + T_s (k K u + (v0 - K u)(1 - a^k)/(1 - a)).
    """
    a = 1.0 - model.sample_time_s / model.time_constant_s
    target = model.velocity_gain * np.asarray(u, float)
    v0 = np.asarray(v0, float)
    ak = a**k
    v = target + ak * (v0 - target)
    p = np.asarray(p0, float) + model.sample_time_s * (k * target + (v0 - target) * (1.0 - ak) / (1.0 - a))
    return p, v


def first_order_response(v0, references, period, tau, gain=1.0):
    """Exact (continuous) first-order response sampled at the period ends, u held per period.
    Returns (len(references) + 1, 3), row 0 = v0."""
    e = math.exp(-period / tau)
    v = np.asarray(v0, float).copy()
    out = [v.copy()]
    for u in references:
        target = gain * np.asarray(u, float)
        v = target + (v - target) * e
        out.append(v.copy())
    return np.array(out)


def first_order_at(times, references, period, tau, gain=1.0):
    """Exact first-order response from rest at arbitrary times (rest before t = 0), with
    references[k] held on [k period, (k + 1) period). Returns (len(times), 3)."""
    refs = gain * np.asarray(references, float)
    ends = first_order_response(np.zeros(3), references, period, tau, gain)
    out = np.zeros((len(times), 3))
    for i, t in enumerate(times):
        if t <= 0.0:
            continue
        k = min(int(math.floor(t / period + 1e-9)), len(refs) - 1)
        out[i] = refs[k] + (ends[k] - refs[k]) * math.exp(-(t - k * period) / tau)
    return out


def crossing_time(times, values, level):
    """First time the sampled signal reaches `level`, linearly interpolated."""
    i = int(np.argmax(values >= level))
    assert values[i] >= level and i > 0
    return times[i - 1] + (level - values[i - 1]) / (values[i] - values[i - 1]) * (times[i] - times[i - 1])


def random_references(rng, total_s, period, low=0.5, high=2.5, speed=1.0):
    """Piecewise-constant references in [-speed, speed]^3, each held low..high s."""
    refs = []
    while len(refs) * period < total_s:
        u = rng.uniform(-speed, speed, 3)
        refs += [u] * int(round(rng.uniform(low, high) / period))
    return np.array(refs[: int(round(total_s / period))])


# ======================================================================================
# Kinematic plant
# ======================================================================================


class TestKinematic:
    def test_is_a_plant(self):
        plant = KinematicPlant()
        assert isinstance(plant, Plant)
        assert plant.name == "kinematic"
        assert isinstance(plant.state, PlantState)

    @pytest.mark.parametrize("model", [ModelConfig(), ModelConfig(velocity_gain=0.8, time_constant_s=0.3, sample_time_s=0.05)])
    def test_constant_input_matches_closed_form(self, model):
        plant = KinematicPlant(model)
        p0, v0, u = np.array([1.0, -2.0, 0.5]), np.array([0.3, -0.4, 0.1]), np.array([0.9, 0.2, -0.6])
        plant.reset(p0, v0, yaw_rad=0.7)
        for k in range(1, 41):
            st = plant.step(u, model.sample_time_s)
            p, v = euler_closed_form(model, p0, v0, u, k)
            # Same arithmetic up to reassociation: a few ulps of values O(10) -> 1e-12.
            np.testing.assert_allclose(st.position_m, p, rtol=0, atol=1e-12)
            np.testing.assert_allclose(st.velocity_mps, v, rtol=0, atol=1e-12)
            assert st.yaw_rad == pytest.approx(0.7, abs=0)  # yaw is constant
        assert st.time_s == pytest.approx(40 * model.sample_time_s, rel=1e-12)

    def test_varying_input_matches_recursion_and_controller_model(self):
        model = ModelConfig()
        rng = np.random.default_rng(3)
        refs = rng.uniform(-1, 1, (50, 3))
        plant = KinematicPlant(model)
        plant.reset(np.zeros(3), [0.2, 0.0, -0.1])
        p, v = np.zeros(3), np.array([0.2, 0.0, -0.1])
        alpha = model.sample_time_s / model.time_constant_s
        got_p, got_v = [plant.state.position_m], [plant.state.velocity_mps]
        for u in refs:
            p, v = p + model.sample_time_s * v, v + alpha * (model.velocity_gain * u - v)
            st = plant.step(u, model.sample_time_s)
            # Same operations in the same order: bit-identical, but allow 1e-12.
            np.testing.assert_allclose(st.position_m, p, rtol=0, atol=1e-12)
            np.testing.assert_allclose(st.velocity_mps, v, rtol=0, atol=1e-12)
            got_p.append(st.position_m)
            got_v.append(st.velocity_mps)
        # The controller's own prediction (pcmpc.model) sees exactly the same trajectory.
        pmodel = pytest.importorskip("pcmpc.model")
        mp, mv = pmodel.simulate(model, np.array([0.2, 0.0, -0.1]), refs, np.zeros(3))
        np.testing.assert_allclose(np.array(got_p), mp, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.array(got_v), mv, rtol=0, atol=1e-12)

    def test_steady_state_is_gain_times_reference(self):
        model = ModelConfig(velocity_gain=0.8)
        plant = KinematicPlant(model)
        u = np.array([1.0, -0.5, 0.25])
        for _ in range(300):
            st = plant.step(u, TS)
        # Residual a^300 * |v0 - K u| = 0.8^300 ~ 1e-29: anything above 1e-12 is a bug.
        np.testing.assert_allclose(st.velocity_mps, 0.8 * u, rtol=0, atol=1e-12)

    def test_long_duration_is_split_into_model_steps(self):
        model = ModelConfig()
        a, b = KinematicPlant(model), KinematicPlant(model)
        u = [1.0, 0.0, -1.0]
        a.step(u, 3 * TS)
        for _ in range(3):
            b.step(u, TS)
        np.testing.assert_allclose(a.state.position_m, b.state.position_m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.state.velocity_mps, b.state.velocity_mps, rtol=0, atol=1e-12)

    def test_substeps_use_duration_over_substeps(self):
        # substeps = m is Euler with h = T_s / m: compare with the closed form at that step.
        m = 10
        fine = ModelConfig(sample_time_s=TS / m)
        plant = KinematicPlant(ModelConfig(), substeps=m)
        u, v0 = np.array([1.0, 0.5, 0.0]), np.array([0.0, 0.0, 0.3])
        plant.reset(np.zeros(3), v0)
        for _ in range(5):
            plant.step(u, TS)
        p, v = euler_closed_form(fine, np.zeros(3), v0, u, 5 * m)
        np.testing.assert_allclose(plant.state.position_m, p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(plant.state.velocity_mps, v, rtol=0, atol=1e-12)
        # And it converges to the continuous response: Euler's error is O(h) ~ h/(2 tau) of
        # |v0 - K u| per unit of t/tau -> with h = 0.01 s, tau = 0.5 s, below 1 %.
        exact = first_order_response(v0, [u] * 5, TS, TAU)[-1]
        assert np.max(np.abs(plant.state.velocity_mps - exact)) < 0.01 * np.max(np.abs(v0 - u))

    def test_noise_statistics(self):
        sigma = 0.05
        model = ModelConfig()
        alpha = model.sample_time_s / model.time_constant_s
        plant = KinematicPlant(model, velocity_noise_std_mps=sigma, rng=np.random.default_rng(42))
        n = 20000
        v = np.empty((n + 1, 3))
        v[0] = plant.state.velocity_mps
        for k in range(n):
            v[k + 1] = plant.step(np.zeros(3), TS).velocity_mps
        # The noise is recovered exactly: w_k = v_{k+1} - (1 - alpha) v_k.
        w = v[1:] - (1.0 - alpha) * v[:-1]
        count = w.size  # 60000 i.i.d. N(0, sigma^2) samples
        # 5-sigma bounds of the estimators: mean sigma/sqrt(N); std sigma/sqrt(2N).
        assert abs(w.mean()) < 5 * sigma / math.sqrt(count)
        assert abs(w.std() - sigma) < 5 * sigma / math.sqrt(2 * count)
        # Independent across axes and steps: correlations ~ N(0, 1/n), 5/sqrt(n) = 0.035.
        corr = np.corrcoef(w.T)
        assert np.max(np.abs(corr - np.eye(3))) < 5 / math.sqrt(n)
        for axis in range(3):
            lag1 = np.corrcoef(w[1:, axis], w[:-1, axis])[0, 1]
            assert abs(lag1) < 5 / math.sqrt(n)
        # Stationary variance of the AR(1) v_{k+1} = a v_k + w_k: sigma^2 / (1 - a^2).
        # Effective sample count N (1 - a^2)/(1 + a^2) ~ 13000 -> 5-sigma relative bound of
        # the variance estimate 5 sqrt(2/13000) ~ 6 %; use 8 %.
        a = 1.0 - alpha
        assert v[1000:].var() == pytest.approx(sigma**2 / (1 - a**2), rel=0.08)

    def test_noise_per_sample_time_independent_of_substeps(self):
        # With tau huge the velocity is a random walk: its increment over one period has
        # variance sigma^2 whatever the substeps (the noise scales with sqrt(h / T_s)).
        sigma = 0.1
        model = ModelConfig(time_constant_s=1e9)
        for substeps in (1, 5):
            plant = KinematicPlant(model, sigma, np.random.default_rng(7), substeps=substeps)
            inc = []
            for _ in range(4000):
                before = plant.state.velocity_mps
                inc.append(plant.step(np.zeros(3), TS).velocity_mps - before)
            # 12000 samples: 5-sigma relative bound of the std 5/sqrt(24000) ~ 3.2 %.
            assert np.std(inc) == pytest.approx(sigma, rel=0.035)

    def test_seeded_noise_is_reproducible(self):
        runs = []
        for seed in (5, 5, 6):
            plant = KinematicPlant(velocity_noise_std_mps=0.1, rng=np.random.default_rng(seed))
            for _ in range(10):
                plant.step([1.0, 0.0, 0.0], TS)
            runs.append(plant.state.velocity_mps)
        np.testing.assert_array_equal(runs[0], runs[1])
        assert not np.array_equal(runs[0], runs[2])

    def test_noise_needs_a_generator(self):
        with pytest.raises(ValueError, match="rng"):
            KinematicPlant(velocity_noise_std_mps=0.1)
        with pytest.raises(ValueError, match="rng"):
            KinematicPlant(velocity_noise_std_mps=0.1, rng=42)
        with pytest.raises(ValueError, match="velocity_noise_std_mps"):
            KinematicPlant(velocity_noise_std_mps=-1.0, rng=np.random.default_rng(0))
        with pytest.raises(ValueError, match="substeps"):
            KinematicPlant(substeps=0)

    def test_state_is_read_only(self):
        plant = KinematicPlant()
        st = plant.step([1.0, 0.0, 0.0], TS)
        with pytest.raises(ValueError):
            st.velocity_mps[0] = 5.0
        assert plant.state.velocity_mps[0] == pytest.approx(0.2)


@pytest.mark.parametrize("plant_factory", [KinematicPlant, QuadrotorPlant], ids=["kinematic", "quadrotor"])
class TestBoundary:
    @pytest.mark.parametrize("bad", [[1.0, 2.0], [[1.0, 2.0, 3.0]], [np.nan, 0, 0], [0, np.inf, 0], "abc", None])
    def test_bad_reference(self, plant_factory, bad):
        plant = plant_factory()
        with pytest.raises(ValueError, match="velocity_reference_mps"):
            plant.step(bad, TS)

    @pytest.mark.parametrize("bad", [0.0, -0.1, np.nan, np.inf, "x"])
    def test_bad_duration(self, plant_factory, bad):
        plant = plant_factory()
        with pytest.raises(ValueError, match="duration_s"):
            plant.step([0.0, 0.0, 0.0], bad)

    def test_bad_reset(self, plant_factory):
        plant = plant_factory()
        with pytest.raises(ValueError, match="position_m"):
            plant.reset([0.0, np.nan, 0.0])
        with pytest.raises(ValueError, match="velocity_mps"):
            plant.reset([0.0, 0.0, 0.0], [1.0, 2.0])
        with pytest.raises(ValueError, match="yaw_rad"):
            plant.reset([0.0, 0.0, 0.0], yaw_rad=np.inf)
        # A refused call leaves the plant as it was.
        assert plant.state.time_s == 0.0


# ======================================================================================
# Quadrotor plant
# ======================================================================================


@pytest.fixture(scope="module")
def rotorpy_objects():
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    return quad_params, Multirotor(quad_params, aero=True), SE3Control(quad_params)


def run(plant, refs, period=TS):
    """Step through refs; returns (times, positions, velocities), row 0 = initial state."""
    st = plant.state
    t, p, v = [st.time_s], [st.position_m], [st.velocity_mps]
    for u in refs:
        st = plant.step(u, period)
        t.append(st.time_s)
        p.append(st.position_m)
        v.append(st.velocity_mps)
    return np.array(t), np.array(p), np.array(v)


class TestQuadrotorModel:
    """The compiled kernels are rotorpy's model, term by term."""

    def test_derivative_matches_rotorpy(self, rotorpy_objects):
        from pcmpc.sim.plants import quadrotor as plants

        _, veh, _ = rotorpy_objects
        plant = QuadrotorPlant()
        rng = np.random.default_rng(0)
        for _ in range(100):
            s = np.zeros(20)  # rotorpy layout: x v q w wind rotor_speeds
            s[0:3] = rng.normal(size=3)
            s[3:6] = 3 * rng.normal(size=3)
            q = rng.normal(size=4)
            s[6:10] = q / np.linalg.norm(q) * (1 + 0.01 * rng.normal())  # RK4 stages: |q| != 1
            s[10:13] = 2 * rng.normal(size=3)
            s[13:16] = rng.normal(size=3)
            s[16:] = rng.uniform(200, 1500, 4)
            cmd = rng.uniform(0, 1500, 4)
            ref = veh._s_dot_fn(0.0, s, cmd)
            mine = np.empty(17)
            plants._state_derivative(
                np.r_[s[:13], s[16:]], cmd, s[13:16], plant._phys, plant._inertia, plant._inv_inertia,
                plant._geometry, plant._directions, mine,
            )
            # Same formulas, different summation order: relative error a few ulps of the
            # largest term (rotor acceleration ~ 3e5 rad/s^2) -> 1e-12 relative.
            np.testing.assert_allclose(mine, np.r_[ref[:13], ref[16:]], rtol=1e-12, atol=1e-12 * np.abs(ref).max())

    def test_control_law_matches_se3control(self, rotorpy_objects):
        from pcmpc.sim.plants import quadrotor as plants

        _, _, se3 = rotorpy_objects
        plant = QuadrotorPlant()
        rng = np.random.default_rng(1)
        for _ in range(100):
            q = rng.normal(size=4)
            st = {"x": rng.normal(size=3), "v": rng.normal(size=3), "q": q / np.linalg.norm(q),
                  "w": rng.normal(size=3), "wind": np.zeros(3), "rotor_speeds": np.full(4, 500.0)}
            flat = {"x": rng.normal(size=3), "x_dot": rng.normal(size=3), "x_ddot": rng.normal(size=3),
                    "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3), "yaw": rng.uniform(-3, 3), "yaw_dot": 0.0}
            ref = se3.update(0.0, st, flat)["cmd_motor_speeds"]
            mine = np.empty(4)
            s = np.r_[st["x"], st["v"], st["q"], st["w"], st["rotor_speeds"]]
            plants._se3_command(s, flat["x"], flat["x_dot"], flat["x_ddot"], flat["yaw"], plant._kp, plant._kd,
                                plant._kp_att, plant._kd_att, se3.mass, se3.g, plant._inertia, plant._tm_to_f,
                                se3.k_eta, mine)
            # sqrt of sums of O(1e5) terms, reordered: 1e-9 relative is ~1e4 ulps of slack.
            np.testing.assert_allclose(mine, ref, rtol=1e-9, atol=1e-9)

    def test_backends_agree(self):
        refs = [[1.0, 0.5, -0.3]] * 5 + [[-0.5, 0.0, 0.4]] * 5
        fast, slow = QuadrotorPlant(), QuadrotorPlant(backend="rotorpy")
        for plant in (fast, slow):
            plant.reset([0.0, 0.0, 1.0], yaw_rad=0.3)
        _, pf, vf = run(fast, refs)
        _, ps, vs = run(slow, refs)
        # rotorpy integrates each 5 ms step with RK45 (rtol 1e-3, atol 1e-6 on the state,
        # whose per-step change is ~1e-2): local errors <~1e-5, over 200 steps <~2e-3.
        # Measured ~1e-5; the bound is 2e-3 m/s and 2e-3 m.
        np.testing.assert_allclose(vf, vs, rtol=0, atol=2e-3)
        np.testing.assert_allclose(pf, ps, rtol=0, atol=2e-3)
        np.testing.assert_allclose(fast.full_state.quaternion_xyzw, slow.full_state.quaternion_xyzw, atol=2e-3)
        assert slow.peak_rotor_speed_radps <= slow.rotor_speed_max_radps


class TestQuadrotorBehaviour:
    def test_is_a_plant(self):
        plant = QuadrotorPlant()
        assert isinstance(plant, Plant)
        assert plant.name == "quadrotor-hummingbird"

    def test_hover_start(self, rotorpy_objects):
        params, _, _ = rotorpy_objects
        plant = QuadrotorPlant()
        plant.reset([1.0, 2.0, 3.0])
        full = plant.full_state
        # Thrust of the start rotor speeds balances the weight exactly.
        thrust = params["k_eta"] * np.sum(full.rotor_speeds_radps**2)
        assert thrust == pytest.approx(params["mass"] * 9.81, rel=1e-12)
        assert np.all(full.rotor_speeds_radps < params["rotor_speed_max"])
        # rotorpy's default initial rotor speed (1788.53 rad/s) is above this vehicle's
        # limit: starting from it would be clipped to 1500 rad/s, i.e. ~10x the weight.
        assert 1788.53 > params["rotor_speed_max"]
        # First step, zero reference: no transient. At the exact equilibrium the state
        # moves only by rounding; 1e-9 m/s, 1e-6 rad/s and 1e-6 rad/s of rotor speed
        # are far below what any start transient would produce (metres per second).
        st = plant.step([0.0, 0.0, 0.0], TS)
        full = plant.full_state
        assert np.max(np.abs(st.velocity_mps)) < 1e-9
        assert np.max(np.abs(full.body_rates_radps)) < 1e-6
        assert np.max(np.abs(full.rotor_speeds_radps - plant.hover_rotor_speed_radps)) < 1e-6

    @pytest.mark.parametrize("yaw", [0.0, 1.2])
    def test_hover_holds_for_two_seconds(self, yaw):
        plant = QuadrotorPlant()
        start = np.array([0.5, -1.0, 2.0])
        plant.reset(start, yaw_rad=yaw)
        _, p, v = run(plant, [np.zeros(3)] * 20)
        # "A few mm" spec; the hover equilibrium is exact, so any drift is a bug.
        assert np.max(np.linalg.norm(p - start, axis=1)) < 3e-3
        assert np.max(np.abs(v)) < 1e-3
        assert plant.state.yaw_rad == pytest.approx(yaw, abs=1e-6)

    def test_step_response_is_first_order(self):
        plant = QuadrotorPlant()
        start = np.array([0.0, 0.0, 1.5])
        plant.reset(start)
        refs = [np.array([1.0, 0.0, 0.0])] * 60  # 6 s = 12 tau
        t, p, v = run(plant, refs)
        # 63 % rise time. The first-order model gives tau = 0.5 s. The vehicle adds the lag of
        # its attitude loop, ATTITUDE_DELAY_S = 0.091 s: a pure delay shifts the rise time
        # by that much, so +-0.1 s. Sampling at 0.1 s with linear interpolation costs at
        # most h^2/8 |v''| / |v'| ~ 3 ms. (Measured 0.47 s.)
        t63 = crossing_time(t, v[:, 0], 1.0 - math.exp(-1.0))
        assert abs(t63 - TAU) < 0.1, t63
        # Settled within 5 % from 5 tau on (the model: exp(-5) = 0.7 %).
        late = t >= 5 * TAU - 1e-9
        assert np.all(np.abs(v[late, 0] - 1.0) < 0.05)
        # Zero steady-state error (drag feedforward + integrator): 1 % after 12 tau.
        assert abs(v[-1, 0] - 1.0) < 0.01
        # Altitude: translational lift at 1 m/s, 4 k_h v^2 = 0.014 N, is ~0.03 m/s^2; the
        # z loop (kd = 9 1/s plus integrator) turns it into < 4 mm/s of transient vertical
        # speed -> well under 2 cm of altitude change over the run.
        assert np.max(np.abs(p[:, 2] - start[2])) < 0.02
        assert np.max(np.abs(p[:, 1])) < 1e-6  # no cross-coupling into y at yaw 0
        # Actuators: the clip holds, and the follower does not even ask for saturation.
        assert plant.peak_rotor_speed_radps <= plant.rotor_speed_max_radps
        assert plant.peak_commanded_rotor_speed_radps < plant.rotor_speed_max_radps

    def test_sequence_follows_first_order_model(self):
        plant = QuadrotorPlant()
        plant.reset([0.0, 0.0, 5.0], yaw_rad=-0.4)
        refs = random_references(np.random.default_rng(11), 30.0, TS)
        t, p, v = run(plant, refs)
        model = first_order_response(np.zeros(3), refs, TS, TAU)
        err = v - model
        rms = float(np.sqrt(np.mean(err**2)))
        # Bound: the same model delayed by the attitude loop's equivalent delay
        # d = 2 zeta / w_n + tau_m = 2 / sqrt(544) + 0.005 ~ 0.09 s (see the step test).
        # A follower that only lagged by d would score exactly this; the design has to do
        # at least as well (its integrator catches up part of the lag: measured ~0.6x).
        # For orientation, the analytic estimate for jumps D ~ U(-1,1) - U(-1,1) held
        # ~1.5 s is sqrt((d/tau)^2 (tau/2) E[D^2] / E[T]) ~ 0.06 m/s.
        delayed = first_order_at(t - ATTITUDE_DELAY_S, refs, TS, TAU)
        bound = float(np.sqrt(np.mean((delayed - model) ** 2)))
        assert 0.03 < bound < 0.1  # the sequence really excites the lag
        assert rms < bound, (rms, bound)
        # The worst error sits right after jumps; bounded by the delayed model's worst.
        assert np.max(np.abs(err)) < np.max(np.abs(delayed - model))
        assert plant.peak_rotor_speed_radps <= plant.rotor_speed_max_radps

    def test_inner_step_is_converged(self):
        refs = random_references(np.random.default_rng(2), 4.0, TS)
        coarse, fine = QuadrotorPlant(), QuadrotorPlant(inner_step_s=0.001)
        _, pc, vc = run(coarse, refs)
        _, pf, vf = run(fine, refs)
        # The error is first order in h (the held SE3 command, not RK4, dominates): measured
        # 2.6e-3 m/s here and <= 8e-3 m/s over 20 s of references at h = 5 ms against
        # h -> 0, several times below the model mismatch of
        # test_sequence_follows_first_order_model (~0.03 m/s RMS); bound it at 1e-2.
        assert np.max(np.abs(vc - vf)) < 1e-2
        assert np.max(np.abs(pc - pf)) < 1e-2

    def test_wind_is_rejected(self):
        plant = QuadrotorPlant(wind_mps=(1.0, 0.0, 0.0))
        plant.reset([0.0, 0.0, 1.0])
        _, p, v = run(plant, [np.zeros(3)] * 100)
        # Drag of 1 m/s of wind (~0.45 m/s^2) first pushes the vehicle (measured peak
        # ~0.07 m/s); the integrator (k_i = 2 1/s^2, with kd = 4 1/s: time constant ~2 s)
        # removes it: below 1 cm/s after 10 s.
        assert np.max(np.abs(v[:, 0])) < 0.15
        assert abs(v[-1, 0]) < 0.01

    def test_integrator_off_leaves_wind_bias(self):
        # The same run without the integrator keeps a velocity bias: proves the test above
        # is sensitive to it.
        plant = QuadrotorPlant(wind_mps=(1.0, 0.0, 0.0), velocity_integral_gain_per_s2=0.0)
        plant.reset([0.0, 0.0, 1.0])
        _, _, v = run(plant, [np.zeros(3)] * 100)
        assert abs(v[-1, 0]) > 0.05

    def test_crazyflie_hovers_and_settles(self):
        plant = QuadrotorPlant(vehicle="crazyflie")
        plant.reset([0.0, 0.0, 1.0])
        _, p, v = run(plant, [np.array([0.0, 0.5, 0.0])] * 40)
        assert abs(v[-1, 1] - 0.5) < 0.025  # 5 % after 8 tau
        assert np.max(np.abs(p[:, 2] - 1.0)) < 0.02
        assert plant.peak_rotor_speed_radps <= plant.rotor_speed_max_radps

    def test_full_state_for_logging(self):
        plant = QuadrotorPlant()
        plant.reset([0.0, 0.0, 1.0], yaw_rad=0.5)
        plant.step([1.0, 0.0, 0.0], TS)
        full = plant.full_state
        assert full.quaternion_xyzw.shape == (4,)
        assert np.linalg.norm(full.quaternion_xyzw) == pytest.approx(1.0, abs=1e-12)
        assert full.rotor_speeds_radps.shape == (4,)
        assert np.linalg.norm(full.body_rates_radps) > 0.0  # it is tilting
        assert plant.follower_velocity_mps[0] == pytest.approx(1.0 - math.exp(-TS / TAU), rel=1e-12)
        d = full.as_rotorpy_dict()
        assert set(d) == {"x", "v", "q", "w", "wind", "rotor_speeds"}
        np.testing.assert_array_equal(d["v"], plant.state.velocity_mps)
        with pytest.raises(ValueError):
            full.position_m[0] = 1.0

    def test_bad_constructor_arguments(self):
        with pytest.raises(ValueError, match="vehicle"):
            QuadrotorPlant(vehicle="millennium-falcon")
        with pytest.raises(ValueError, match="backend"):
            QuadrotorPlant(backend="fortran")
        with pytest.raises(ValueError, match="inner_step_s"):
            QuadrotorPlant(inner_step_s=0.0)
        with pytest.raises(ValueError, match="wind_mps"):
            QuadrotorPlant(wind_mps=(1.0, np.nan, 0.0))

    def test_too_large_inner_step_is_reported(self):
        # 20 ms is beyond the stability limit of the sampled attitude loop (~12 ms).
        plant = QuadrotorPlant(inner_step_s=0.02)
        with pytest.raises(RuntimeError, match="diverged"):
            for _ in range(100):
                plant.step([1.0, -1.0, 0.5], TS)

    def test_any_duration_is_split_into_inner_steps(self):
        # 0.0123 s is not a multiple of 5 ms: 3 equal inner steps; time adds up exactly.
        plant = QuadrotorPlant()
        for _ in range(7):
            plant.step([0.2, 0.0, 0.0], 0.0123)
        assert plant.state.time_s == pytest.approx(7 * 0.0123, rel=1e-12)
        assert plant.state.velocity_mps[0] > 0.0
