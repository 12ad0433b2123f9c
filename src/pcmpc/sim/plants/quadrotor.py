"""The quadrotor plant: a rotorpy rigid body with rotor dynamics, flown by SE3Control behind a
first-order-model trajectory follower (the package docstring describes the chain).

Integration: fixed inner step (default 5 ms), the SE3 command held over each inner step (a
200 Hz low-level controller), RK4 over the rigid body + rotor state. Two interchangeable
backends compute that same model:

* ``backend="numba"`` (default): the rotorpy equations (``Multirotor._s_dot_fn``,
  ``SE3Control.update``) written out in compiled loops over rotorpy's own parameters and
  controller gains, ~1500x faster than real time (bench/quadrotor_realtime.py). ``tests/test_plants.py`` checks
  the derivative and the control law against rotorpy's to ~1e-12 at random states and
  checks whole trajectories against the ``rotorpy`` backend.
* ``backend="rotorpy"``: calls ``SE3Control.update`` and ``Multirotor.step`` (scipy's
  adaptive RK45) at every inner step; the reference, ~2x real time. Note
  ``Multirotor.step`` draws its motor noise from numpy's global generator even when the
  noise is zero; the drawn values are multiplied by zero and change nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ...config import ModelConfig
from .base import PlantState, finite, frozen, positive_duration, vector3

__all__ = ["QuadrotorFullState", "QuadrotorPlant", "VEHICLES", "BACKENDS"]

#: vehicle name -> module of rotorpy holding its ``quad_params`` dict
VEHICLES: dict[str, str] = {
    "hummingbird": "rotorpy.vehicles.hummingbird_params",
    "crazyflie": "rotorpy.vehicles.crazyflie_params",
}

#: integration backends of QuadrotorPlant
BACKENDS: tuple[str, ...] = ("numba", "rotorpy")


# --------------------------------------------------------------------------------------
# Quadrotor: compiled dynamics, SE(3) control law and follower
# --------------------------------------------------------------------------------------

# Layout of the scalar parameter vector handed to the kernels.
_MASS, _G, _K_ETA, _K_M, _K_D, _K_Z, _K_H, _K_FLAP, _TAU_M, _C_DX, _C_DY, _C_DZ, _AERO = range(13)
_N_PHYS = 13
# State vector: x (3), v (3), q [x, y, z, w] (4), body rates (3), rotor speeds (n).
_X, _V, _Q, _W, _ROTORS = 0, 3, 6, 10, 13


@nb.njit(cache=True, nogil=True)
def _rotation(q):  # pragma: no cover - compiled
    """Body-to-world rotation matrix (3, 3) of a quaternion [x, y, z, w] (normalised
    here, as scipy does, so RK4 stages with |q| != 1 still see a rotation)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    x = q[0] / n
    y = q[1] / n
    z = q[2] / n
    w = q[3] / n
    r = np.empty((3, 3))
    r[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[0, 1] = 2.0 * (x * y - z * w)
    r[0, 2] = 2.0 * (x * z + y * w)
    r[1, 0] = 2.0 * (x * y + z * w)
    r[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[1, 2] = 2.0 * (y * z - x * w)
    r[2, 0] = 2.0 * (x * z - y * w)
    r[2, 1] = 2.0 * (y * z + x * w)
    r[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r


@nb.njit(cache=True, nogil=True)
def _state_derivative(s, cmd, wind, phys, inertia, inv_inertia, geometry, directions, out):  # pragma: no cover
    """ds/dt of the quadrotor, rotorpy's model (Multirotor._s_dot_fn) without ground contact.

    s (13 + n,) state; cmd (n,) rotor speed commands, rad/s, already clipped; wind (3,)
    world-frame air velocity, m/s; phys (_N_PHYS,) scalars; inertia, inv_inertia (3, 3);
    geometry (n, 3) rotor hub positions in the body frame, m; directions (n,) +-1 spin
    directions; out (13 + n,) written.
    """
    n = geometry.shape[0]
    mass = phys[_MASS]
    k_eta = phys[_K_ETA]
    k_m = phys[_K_M]
    k_d = phys[_K_D]
    k_z = phys[_K_Z]
    k_h = phys[_K_H]
    k_flap = phys[_K_FLAP]
    aero = phys[_AERO] > 0.5
    r = _rotation(s[_Q:_Q + 4])
    wx = s[_W]
    wy = s[_W + 1]
    wz = s[_W + 2]
    # Airspeed in the body frame: R^T (v - wind).
    ax = s[_V] - wind[0]
    ay = s[_V + 1] - wind[1]
    az = s[_V + 2] - wind[2]
    vbx = r[0, 0] * ax + r[1, 0] * ay + r[2, 0] * az
    vby = r[0, 1] * ax + r[1, 1] * ay + r[2, 1] * az
    vbz = r[0, 2] * ax + r[1, 2] * ay + r[2, 2] * az
    fx = 0.0
    fy = 0.0
    fz = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(n):
        rx = geometry[i, 0]
        ry = geometry[i, 1]
        rz = geometry[i, 2]
        om = s[_ROTORS + i]
        # Local airspeed at the hub: body airspeed + w x r_i.
        lx = vbx + wy * rz - wz * ry
        ly = vby + wz * rx - wx * rz
        lz = vbz + wx * ry - wy * rx
        hx = 0.0
        hy = 0.0
        hz = k_eta * om * om  # thrust along body z
        tx = 0.0
        ty = 0.0
        tz = directions[i] * k_m * om * om  # rotor drag torque about body z
        if aero:
            hz += k_h * (lx * lx + ly * ly)  # translational lift
            hx -= om * k_d * lx  # rotor drag (H force) and induced inflow
            hy -= om * k_d * ly
            hz -= om * k_z * lz
            tx -= k_flap * om * ly  # flapping moment: -k_flap om (l x e3)
            ty += k_flap * om * lx
        fx += hx
        fy += hy
        fz += hz
        # Moment of the hub force about the centre of mass: r_i x f_i.
        mx += ry * hz - rz * hy + tx
        my += rz * hx - rx * hz + ty
        mz += rx * hy - ry * hx + tz
    if aero:
        speed = math.sqrt(vbx * vbx + vby * vby + vbz * vbz)
        fx -= speed * phys[_C_DX] * vbx  # parasitic drag at the centre of mass
        fy -= speed * phys[_C_DY] * vby
        fz -= speed * phys[_C_DZ] * vbz
    for i in range(3):
        out[_X + i] = s[_V + i]
        out[_V + i] = (r[i, 0] * fx + r[i, 1] * fy + r[i, 2] * fz) / mass
    out[_V + 2] -= phys[_G]
    qx = s[_Q]
    qy = s[_Q + 1]
    qz = s[_Q + 2]
    qw = s[_Q + 3]
    # q' = 1/2 q (x) [w, 0], body rates, scalar-last.
    out[_Q] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[_Q + 1] = 0.5 * (qw * wy + qz * wx - qx * wz)
    out[_Q + 2] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[_Q + 3] = -0.5 * (qx * wx + qy * wy + qz * wz)
    # Euler's equation: w' = J^-1 (M - w x J w).
    jx = inertia[0, 0] * wx + inertia[0, 1] * wy + inertia[0, 2] * wz
    jy = inertia[1, 0] * wx + inertia[1, 1] * wy + inertia[1, 2] * wz
    jz = inertia[2, 0] * wx + inertia[2, 1] * wy + inertia[2, 2] * wz
    cx = mx - (wy * jz - wz * jy)
    cy = my - (wz * jx - wx * jz)
    cz = mz - (wx * jy - wy * jx)
    for i in range(3):
        out[_W + i] = inv_inertia[i, 0] * cx + inv_inertia[i, 1] * cy + inv_inertia[i, 2] * cz
    tau_m = phys[_TAU_M]
    for i in range(n):
        out[_ROTORS + i] = (cmd[i] - s[_ROTORS + i]) / tau_m


@nb.njit(cache=True, nogil=True)
def _se3_command(s, p_des, v_des, a_des, yaw_des, kp, kd, kp_att, kd_att, mass, g, inertia, tm_to_f, k_eta, out):  # pragma: no cover
    """Rotor speed commands (rad/s, unclipped, into out (n,)) of rotorpy's SE3Control.update
    (Lee, Leok, McClamroch 2010) for the flat outputs (p_des, v_des, a_des, yaw_des),
    zero yaw rate. kp, kd (3,) position / velocity gains, 1/s^2 and 1/s; kp_att, kd_att
    attitude gains; tm_to_f (n, 4) maps [thrust, moment] to rotor forces."""
    f0 = mass * (-kp[0] * (s[_X] - p_des[0]) - kd[0] * (s[_V] - v_des[0]) + a_des[0])
    f1 = mass * (-kp[1] * (s[_X + 1] - p_des[1]) - kd[1] * (s[_V + 1] - v_des[1]) + a_des[1])
    f2 = mass * (-kp[2] * (s[_X + 2] - p_des[2]) - kd[2] * (s[_V + 2] - v_des[2]) + a_des[2] + g)
    r = _rotation(s[_Q:_Q + 4])
    thrust = f0 * r[0, 2] + f1 * r[1, 2] + f2 * r[2, 2]  # desired force projected on b3
    nf = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    b3 = np.array([f0 / nf, f1 / nf, f2 / nf])
    c1 = np.array([math.cos(yaw_des), math.sin(yaw_des), 0.0])
    b2 = np.cross(b3, c1)
    b2 /= math.sqrt(b2[0] * b2[0] + b2[1] * b2[1] + b2[2] * b2[2])
    b1 = np.cross(b2, b3)
    rd = np.empty((3, 3))
    rd[:, 0] = b1
    rd[:, 1] = b2
    rd[:, 2] = b3
    se = 0.5 * (rd.T @ r - r.T @ rd)
    w = s[_W:_W + 3].copy()
    ang = np.empty(3)
    ang[0] = -kp_att * (-se[1, 2]) - kd_att * w[0]
    ang[1] = -kp_att * se[0, 2] - kd_att * w[1]
    ang[2] = -kp_att * (-se[0, 1]) - kd_att * w[2]
    moment = inertia @ ang + np.cross(w, inertia @ w)
    tm = np.array([thrust, moment[0], moment[1], moment[2]])
    forces = tm_to_f @ tm
    for i in range(out.shape[0]):
        x = forces[i] / k_eta
        out[i] = math.copysign(math.sqrt(abs(x)), x)


@nb.njit(cache=True, nogil=True)
def _rk4_step(s, cmd, h, wind, phys, inertia, inv_inertia, geometry, directions, smin, smax):  # pragma: no cover
    """One RK4 step of length h (s) with the rotor commands held; renormalises q and clips
    the rotor speeds into [smin, smax] as Multirotor.step does. Returns the new state."""
    m = s.shape[0]
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    _state_derivative(s, cmd, wind, phys, inertia, inv_inertia, geometry, directions, k1)
    _state_derivative(s + 0.5 * h * k1, cmd, wind, phys, inertia, inv_inertia, geometry, directions, k2)
    _state_derivative(s + 0.5 * h * k2, cmd, wind, phys, inertia, inv_inertia, geometry, directions, k3)
    _state_derivative(s + h * k3, cmd, wind, phys, inertia, inv_inertia, geometry, directions, k4)
    out = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    qn = math.sqrt(out[_Q] ** 2 + out[_Q + 1] ** 2 + out[_Q + 2] ** 2 + out[_Q + 3] ** 2)
    for i in range(4):
        out[_Q + i] /= qn
    for i in range(_ROTORS, m):
        out[i] = min(max(out[i], smin), smax)
    return out


@nb.njit(cache=True, nogil=True)
def _reference(p0, v0, target, tau, t, drag_lin, drag_quad, integ, p_des, v_des, a_des):  # pragma: no cover
    """Follower reference at time t (s) into the control period, into p_des, v_des, a_des (3,).

    The exact solution of v_des' = (target - v_des) / tau from v_des(0) = v0 (m/s),
    p_des' = v_des from p_des(0) = p0 (m); target = K_v u. The acceleration fed forward is
    the model's (target - v_des) / tau plus drag compensation (drag_lin (3,) 1/s times
    v_des, drag_quad (3,) 1/m times |v_des| v_des) plus the integral term integ (3,) m/s^2.
    """
    e = math.exp(-t / tau)
    for i in range(3):
        v_des[i] = target[i] + (v0[i] - target[i]) * e
    speed = math.sqrt(v_des[0] * v_des[0] + v_des[1] * v_des[1] + v_des[2] * v_des[2])
    for i in range(3):
        p_des[i] = p0[i] + target[i] * t + (v0[i] - target[i]) * tau * (1.0 - e)
        a_des[i] = (target[i] - v_des[i]) / tau + drag_lin[i] * v_des[i] + drag_quad[i] * speed * v_des[i] + integ[i]


@nb.njit(cache=True, nogil=True)
def _integrate_error(integ, ki, limit, v_des, v, h):  # pragma: no cover
    """Velocity-error integrator a_I += ki h (v_des - v), clamped to +-limit (anti-windup)."""
    for i in range(3):
        integ[i] = min(max(integ[i] + ki * h * (v_des[i] - v[i]), -limit), limit)


@nb.njit(cache=True, nogil=True)
def _period_kernel(
    s, p0, v0, target, tau, yaw, duration, n_inner, wind, phys, inertia, inv_inertia, geometry,
    directions, kp, kd, kp_att, kd_att, tm_to_f, smin, smax, integ, ki, integ_limit, drag_lin,
    drag_quad, peaks,
):  # pragma: no cover - compiled
    """One control period: n_inner inner steps of duration / n_inner, each: follower
    reference -> SE3 command (held) -> RK4. Returns the final state; updates integ (3,)
    and peaks (2,) = [max rotor speed, max unclipped command], rad/s, in place."""
    h = duration / n_inner
    p_des = np.empty(3)
    v_des = np.empty(3)
    a_des = np.empty(3)
    cmd = np.empty(geometry.shape[0])
    for k in range(n_inner):
        _reference(p0, v0, target, tau, k * h, drag_lin, drag_quad, integ, p_des, v_des, a_des)
        _se3_command(s, p_des, v_des, a_des, yaw, kp, kd, kp_att, kd_att, phys[_MASS], phys[_G], inertia, tm_to_f, phys[_K_ETA], cmd)
        for i in range(cmd.shape[0]):
            peaks[1] = max(peaks[1], cmd[i])
            cmd[i] = min(max(cmd[i], smin), smax)
        s = _rk4_step(s, cmd, h, wind, phys, inertia, inv_inertia, geometry, directions, smin, smax)
        _reference(p0, v0, target, tau, (k + 1) * h, drag_lin, drag_quad, integ, p_des, v_des, a_des)
        _integrate_error(integ, ki, integ_limit, v_des, s[_V:_V + 3], h)
        for i in range(_ROTORS, s.shape[0]):
            peaks[0] = max(peaks[0], s[i])
    return s


def _yaw_of(q: np.ndarray) -> float:
    """Heading (rad) of the body x axis of quaternion [x, y, z, w]."""
    x, y, z, w = (float(c) for c in q)
    return math.atan2(2.0 * (x * y + z * w), 1.0 - 2.0 * (y * y + z * z))


def _yaw_quaternion(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)])


@dataclass(frozen=True)
class QuadrotorFullState:
    """Everything rotorpy tracks about the vehicle, for logging.

    time_s: s. position_m, velocity_mps: (3,) world frame. quaternion_xyzw: (4,) body to
    world, scalar last. body_rates_radps: (3,) body frame. rotor_speeds_radps: (n,).
    wind_mps: (3,) world frame. Arrays are read-only.
    """

    time_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    quaternion_xyzw: np.ndarray
    body_rates_radps: np.ndarray
    rotor_speeds_radps: np.ndarray
    wind_mps: np.ndarray

    def as_rotorpy_dict(self) -> dict[str, np.ndarray]:
        """The state in rotorpy's dict form (keys x, v, q, w, wind, rotor_speeds), copies."""
        return {
            "x": np.array(self.position_m),
            "v": np.array(self.velocity_mps),
            "q": np.array(self.quaternion_xyzw),
            "w": np.array(self.body_rates_radps),
            "wind": np.array(self.wind_mps),
            "rotor_speeds": np.array(self.rotor_speeds_radps),
        }


class QuadrotorPlant:
    """A rotorpy quadrotor flown by a first-order-model trajectory follower and SE3Control.

    Parameters
    ----------
    model: the NMPC's model (K_v, tau_v); the follower shapes the reference with it.
    vehicle: one of ``VEHICLES`` (rotorpy parameter sets); default the AscTec Hummingbird.
    inner_step_s: largest inner (integration and low-level control) step, s. Each
        control period is split into ceil(duration / inner_step_s) equal steps. The error
        is first order in h (the held SE3 command dominates, not RK4): against h -> 0,
        over 20 s of varied references, the velocity differs by at most 2.5e-3 m/s at
        2 ms, 8e-3 m/s at 5 ms (the default: well below the ~0.03 m/s RMS model
        mismatch), 6e-2 m/s at 10 ms; 12.5 ms and above go unstable (Hummingbird).
    aero: rotorpy's aerodynamic wrenches on (True) or off.
    wind_mps: constant world-frame wind (3,), m/s; the follower does not know it.
    backend: "numba" (compiled rotorpy equations, default) or "rotorpy" (rotorpy's own
        SE3Control.update and Multirotor.step; slow, the reference).
    velocity_integral_gain_per_s2: k_i of the follower's velocity-error integrator, 1/s^2.
    integral_limit_mps2: clamp of that integral term per axis, m/s^2 (anti-windup).
    drag_feedforward: feed forward the vehicle's drag at v_des (rotor drag at hover
        rotor speed + parasitic drag), using rotorpy's coefficients.

    Follower (inside each control period of length T, for the held reference u):
        v_des' = (K_v u - v_des) / tau_v, from the previous period's final v_des,
        p_des' = v_des, from the measured position at the start of the period,
        a_des = (K_v u - v_des) / tau_v + drag(v_des) + a_I,   a_I' = k_i (v_des - v),
    solved exactly in t, tracked by SE3Control with the yaw held at the reset yaw.
    Why: v_des is then exactly the first-order response the NMPC predicts, continuous
    across periods (no reference jumps); starting p_des from the measured position keeps
    the follower from chasing position errors the NMPC did not plan for (the NMPC owns
    position); the drag feedforward and the integrator remove the steady-state velocity
    deficit that drag would otherwise cause (about 10 % at 1 m/s for the Hummingbird,
    because the position error, reset every period, cannot integrate it away).

    There is no ground: z may go negative (the NMPC works in the horizontal plane and
    the runner owns the world). The plant starts hovering at the origin (``reset`` to
    move it). Hover start: rotor
    speeds at sqrt(m g / (n k_eta)), not rotorpy's default (which is above the
    Hummingbird's rotor_speed_max and would launch it upwards).
    """

    def __init__(
        self,
        model: ModelConfig = ModelConfig(),
        vehicle: str = "hummingbird",
        *,
        inner_step_s: float = 0.005,
        aero: bool = True,
        wind_mps: Any = (0.0, 0.0, 0.0),
        backend: str = "numba",
        velocity_integral_gain_per_s2: float = 2.0,
        integral_limit_mps2: float = 3.0,
        drag_feedforward: bool = True,
    ) -> None:
        if not isinstance(model, ModelConfig):
            raise ValueError(f"model must be a ModelConfig, got {model!r}")
        if vehicle not in VEHICLES:
            raise ValueError(f"vehicle must be one of {sorted(VEHICLES)}, got {vehicle!r}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
        h = finite("inner_step_s", inner_step_s)
        if h <= 0.0:
            raise ValueError(f"inner_step_s must be > 0, got {inner_step_s!r}")
        ki = finite("velocity_integral_gain_per_s2", velocity_integral_gain_per_s2)
        if ki < 0.0:
            raise ValueError(f"velocity_integral_gain_per_s2 must be >= 0, got {velocity_integral_gain_per_s2!r}")
        limit = finite("integral_limit_mps2", integral_limit_mps2)
        if limit < 0.0:
            raise ValueError(f"integral_limit_mps2 must be >= 0, got {integral_limit_mps2!r}")

        # rotorpy is an optional dependency (the "sim" extra): imported only here.
        import importlib

        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.multirotor import Multirotor

        params = importlib.import_module(VEHICLES[vehicle]).quad_params
        self._model = model
        self._vehicle_name = vehicle
        self._backend = backend
        self._inner_step = h
        self._ki = ki
        self._integral_limit = limit
        self._wind = vector3("wind_mps", wind_mps)
        self._quad_params = params
        self._se3 = SE3Control(params)
        # Multirotor holds the physical constants (and is the rotorpy backend's integrator);
        # its initial_state is never used because every step passes the state explicitly.
        self._vehicle = Multirotor(params, control_abstraction="cmd_motor_speeds", aero=bool(aero), enable_ground=False)
        veh = self._vehicle
        if veh.num_rotors != 4 or veh.TM_to_f.shape != (4, 4):
            raise ValueError(f"vehicle {vehicle!r}: only 4-rotor vehicles are supported, got {veh.num_rotors}")
        self._n_rotors = int(veh.num_rotors)
        phys = np.zeros(_N_PHYS)
        phys[_MASS] = veh.mass
        phys[_G] = veh.g
        phys[_K_ETA] = veh.k_eta
        phys[_K_M] = veh.k_m
        phys[_K_D] = veh.k_d
        phys[_K_Z] = veh.k_z
        phys[_K_H] = veh.k_h
        phys[_K_FLAP] = veh.k_flap
        phys[_TAU_M] = veh.tau_m
        phys[_C_DX], phys[_C_DY], phys[_C_DZ] = veh.c_Dx, veh.c_Dy, veh.c_Dz
        phys[_AERO] = 1.0 if veh.aero else 0.0
        self._phys = phys
        self._inertia = np.ascontiguousarray(veh.inertia, dtype=float)
        self._inv_inertia = np.ascontiguousarray(veh.inv_inertia, dtype=float)
        self._geometry = np.ascontiguousarray(veh.rotor_geometry, dtype=float)
        self._directions = np.ascontiguousarray(veh.rotor_dir, dtype=float)
        self._speed_min = float(veh.rotor_speed_min)
        self._speed_max = float(veh.rotor_speed_max)
        se3 = self._se3
        # The follower's gains are SE3Control's own (rotorpy's tuning for this vehicle).
        self._kp = np.ascontiguousarray(se3.kp_pos, dtype=float)
        self._kd = np.ascontiguousarray(se3.kd_pos, dtype=float)
        self._kp_att = float(se3.kp_att)
        self._kd_att = float(se3.kd_att)
        self._tm_to_f = np.ascontiguousarray(se3.TM_to_f, dtype=float)

        # Hover: n k_eta w^2 = m g, every rotor equal.
        self._hover_speed = math.sqrt(veh.mass * veh.g / (veh.num_rotors * veh.k_eta))
        if not self._speed_min <= self._hover_speed <= self._speed_max:
            raise ValueError(
                f"vehicle {vehicle!r}: hover rotor speed {self._hover_speed:.1f} rad/s outside "
                f"[{self._speed_min}, {self._speed_max}]"
            )
        # Drag per unit mass near hover, world frame (tilt neglected): rotor drag
        # -k_d * sum(w) * v_xy and induced inflow -k_z * sum(w) * v_z at hover rotor speeds,
        # parasitic drag -c_D |v| v.
        if drag_feedforward and veh.aero:
            rotor_sum = veh.num_rotors * self._hover_speed
            self._drag_lin = np.array([veh.k_d, veh.k_d, veh.k_z]) * rotor_sum / veh.mass
            self._drag_quad = np.array([veh.c_Dx, veh.c_Dy, veh.c_Dz]) / veh.mass
        else:
            self._drag_lin = np.zeros(3)
            self._drag_quad = np.zeros(3)
        self.reset(np.zeros(3))

    # ---------------------------------------------------------------- read-only facts

    @property
    def name(self) -> str:
        return f"quadrotor-{self._vehicle_name}"

    @property
    def model(self) -> ModelConfig:
        return self._model

    @property
    def backend(self) -> str:
        return self._backend

    @property
    def inner_step_s(self) -> float:
        """Largest inner step, s."""
        return self._inner_step

    @property
    def quad_params(self) -> dict[str, Any]:
        """rotorpy's parameter dict of the vehicle (do not mutate)."""
        return self._quad_params

    @property
    def hover_rotor_speed_radps(self) -> float:
        return self._hover_speed

    @property
    def rotor_speed_max_radps(self) -> float:
        return self._speed_max

    @property
    def peak_rotor_speed_radps(self) -> float:
        """Largest rotor speed reached at any inner step since the last reset, rad/s."""
        return float(self._peaks[0])

    @property
    def peak_commanded_rotor_speed_radps(self) -> float:
        """Largest rotor speed commanded by SE3Control (before the clip at
        rotor_speed_max) since the last reset, rad/s: above the max means saturation."""
        return float(self._peaks[1])

    @property
    def follower_velocity_mps(self) -> np.ndarray:
        """The follower's desired velocity v_des (3,) m/s at the end of the last step
        (where the next period's reference starts), read-only."""
        return frozen(self._v_des)

    @property
    def follower_integral_mps2(self) -> np.ndarray:
        """The follower's velocity-error integral term a_I (3,) m/s^2, read-only."""
        return frozen(self._integral)

    @property
    def state(self) -> PlantState:
        s = self._s
        return PlantState(self._t, frozen(s[_X:_X + 3]), frozen(s[_V:_V + 3]), _yaw_of(s[_Q:_Q + 4]))

    @property
    def full_state(self) -> QuadrotorFullState:
        """The full rotorpy state (attitude, body rates, rotor speeds) for logging."""
        s = self._s
        return QuadrotorFullState(
            self._t,
            frozen(s[_X:_X + 3]),
            frozen(s[_V:_V + 3]),
            frozen(s[_Q:_Q + 4]),
            frozen(s[_W:_W + 3]),
            frozen(s[_ROTORS:]),
            frozen(self._wind),
        )

    # ---------------------------------------------------------------- reset / step

    def reset(self, position_m: Any, velocity_mps: Any = (0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> PlantState:
        """Restart at time 0, level, at the given position (3,) m, velocity (3,) m/s and yaw
        (rad), zero body rates, every rotor at the hover speed; the follower restarts with
        v_des = velocity_mps and a zero integral."""
        p = vector3("position_m", position_m)
        v = vector3("velocity_mps", velocity_mps)
        yaw = math.remainder(finite("yaw_rad", yaw_rad), 2.0 * math.pi)
        s = np.zeros(13 + self._n_rotors)
        s[_X:_X + 3] = p
        s[_V:_V + 3] = v
        s[_Q:_Q + 4] = _yaw_quaternion(yaw)
        s[_ROTORS:] = self._hover_speed
        self._s = s
        self._t = 0.0
        self._yaw = yaw
        self._v_des = v.copy()
        self._integral = np.zeros(3)
        self._peaks = np.array([self._hover_speed, self._hover_speed])
        return self.state

    def step(self, velocity_reference_mps: Any, duration_s: float) -> PlantState:
        """Hold the world-frame velocity reference (3,) m/s for duration_s s (one control
        period) and return the state at its end."""
        u = vector3("velocity_reference_mps", velocity_reference_mps)
        duration = positive_duration(duration_s)
        n_inner = max(1, math.ceil(duration / self._inner_step - 1e-9))
        target = self._model.velocity_gain * u
        tau = self._model.time_constant_s
        p0 = self._s[_X:_X + 3].copy()
        v0 = self._v_des.copy()
        if self._backend == "numba":
            s = _period_kernel(
                self._s, p0, v0, target, tau, self._yaw, duration, n_inner, self._wind, self._phys,
                self._inertia, self._inv_inertia, self._geometry, self._directions, self._kp, self._kd,
                self._kp_att, self._kd_att, self._tm_to_f, self._speed_min, self._speed_max,
                self._integral, self._ki, self._integral_limit, self._drag_lin, self._drag_quad, self._peaks,
            )
        else:
            s = self._period_rotorpy(p0, v0, target, tau, duration, n_inner)
        # rotorpy's own simulate() gives up at these speeds too (OVER_SPEED, OVER_SPIN).
        if (
            not np.all(np.isfinite(s))
            or np.linalg.norm(s[_V:_V + 3]) > 100.0
            or np.linalg.norm(s[_W:_W + 3]) > 100.0
        ):
            raise RuntimeError(
                f"{self.name}: the simulation diverged at t = {self._t:.3f} s "
                f"(|v| > 100 m/s, |w| > 100 rad/s or non-finite; inner_step_s = {self._inner_step} too large?)"
            )
        self._s = s
        # v_des at the end of the period: the next period's starting point.
        e = math.exp(-duration / tau)
        self._v_des = target + (v0 - target) * e
        self._t += duration
        return self.state

    def _period_rotorpy(self, p0, v0, target, tau, duration, n_inner) -> np.ndarray:
        """The same control period as _period_kernel, through rotorpy's own objects."""
        h = duration / n_inner
        p_des, v_des, a_des = np.empty(3), np.empty(3), np.empty(3)
        s = self._s
        state = {
            "x": s[_X:_X + 3].copy(),
            "v": s[_V:_V + 3].copy(),
            "q": s[_Q:_Q + 4].copy(),
            "w": s[_W:_W + 3].copy(),
            "wind": self._wind.copy(),
            "rotor_speeds": s[_ROTORS:].copy(),
        }
        zero = np.zeros(3)
        for k in range(n_inner):
            _reference(p0, v0, target, tau, k * h, self._drag_lin, self._drag_quad, self._integral, p_des, v_des, a_des)
            flat = {
                "x": p_des.copy(), "x_dot": v_des.copy(), "x_ddot": a_des.copy(), "x_dddot": zero,
                "x_ddddot": zero, "yaw": self._yaw, "yaw_dot": 0.0,
            }
            control = self._se3.update(self._t + k * h, state, flat)
            self._peaks[1] = max(self._peaks[1], float(np.max(control["cmd_motor_speeds"])))
            state = self._vehicle.step(state, control, h)  # clips commands and speeds itself
            state["wind"] = self._wind.copy()
            _reference(p0, v0, target, tau, (k + 1) * h, self._drag_lin, self._drag_quad, self._integral, p_des, v_des, a_des)
            _integrate_error(self._integral, self._ki, self._integral_limit, v_des, state["v"], h)
            self._peaks[0] = max(self._peaks[0], float(np.max(state["rotor_speeds"])))
        return np.concatenate([state["x"], state["v"], state["q"], state["w"], state["rotor_speeds"]])
