"""The single-shooting optimal control problem (SPEC.md, paper eq. 3-7): one instance
(``Problem``), its kernel form, and evaluation helpers. The compiled kernels are in
``omni_ocp`` (the paper's model; re-exported here, their public path) and ``ground_ocp``
(diff_drive, ackermann).

Decision variable: the input sequence u = (u_0, ..., u_{N-1}), shape (N, 3), stored flat
(3N,) row-major in the kernels (omni: velocity references, m/s; the ground models:
(v_ref m/s, w_ref rad/s or delta_ref rad, 0)). States are eliminated through the model
(config.model.kind, pcmpc.models).

Cost (indexing written down, see docs/design.md):

    f(u) = sum_{j=1..N}   (x_j - x_ref)^T Q_x (x_j - x_ref)
         + sum_{j=0..N-1} (u_j - u_ref)^T Q_u (u_j - u_ref)
         + sum_{j=0..N-1} (u_j - u_{j-1})^T Q_du (u_j - u_{j-1}),   u_{-1} = last applied input.

x_0 does not depend on u and u_N moves no predicted state, so both are dropped (the
paper's sum over j = 0..N differs from this by a constant and by a term in u_N only).

Safety constraints, for every constrained step j in [2, N] and every cloud point o_i:

    g_ji(u) = d_s^2 - |p_j(u) - o_i|^2 <= 0          (horizontal plane only)

(with a footprint, config.footprint: for every covering circle centre c_jm instead of p_j,
at d_s + rho; the ground models' x_j has a heading, omni's does not: docs/design.md).

p_1 = T_s v_0 is fixed by the current velocity (forward Euler), so j = 1 cannot be
influenced and is excluded; its value is reported by ``initial_step_violation_m``.

The constraint is used scaled, g~ = g / (2 d_s), which is d_s - |p - o| to first order
near the boundary: violations and the penalty weight are then in metres whatever d_s
(with the raw d_s^2 - r^2 a small d_s needs a penalty 1 / (4 d_s^2) times larger for the
same violation, and PANOC suffers the conditioning). The penalty / augmented-Lagrangian
term added to f is, for each pair,

    (1 / 2c) * max(0, c * g~_ji + y_ji)^2

with y = 0 for the pure penalty method; this equals (c / 8 d_s^2) h^2 with the paper's
h = max(0, d_s^2 - |p - o|^2). It is C^1 with a piecewise-smooth gradient.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .cloud import reduce_cloud
from .config import ControllerConfig, ModelKind
from .costtogo import NO_HEADING, NO_TERMINAL, TerminalField
from .footprint import Covering
from .ground_ocp import ground_cost_grad_kernel
from .kernel_data import NO_MULTIPLIERS, GroundOcpData, GroundRollout, NeighbourLists, OcpData, Penalty, Rollout
from .models import MotionModel, Trajectory, make_model
from .omni_ocp import (
    FIRST_CONSTRAINED_STEP,
    alm_update_kernel,
    aux_list_radius2,
    cost_grad_kernel,
    extra_violations_kernel,
    hessian_pair,
    neighbour_list_at,
    penalty_pair,
    rollout_kernel,
    step_min_r2_kernel,
    step_mover_excess_kernel,
)

__all__ = [
    "Problem",
    "reach_radii",
    "constraint_distance_m",
    "neighbour_list_at",
    "cost_grad_kernel",
    "rollout_kernel",
    "step_min_r2_kernel",
    "alm_update_kernel",
    "extra_violations_kernel",
    "penalty_pair",
    "hessian_pair",
    "aux_list_radius2",
    "FIRST_CONSTRAINED_STEP",
]


def constraint_distance_m(config: ControllerConfig) -> float:
    """The distance d imposed against the reduced cloud (m): d_s plus the reduction spacing,
    so that d_s holds against every original point (d_s alone without thinning)."""
    return config.safety.distance_m + config.cloud.reduction_spacing_m


def reach_radii(config: ControllerConfig, velocity_mps: np.ndarray) -> np.ndarray:
    """Upper bound on the horizontal distance |p_j| reachable at each step, shape (N+1,), m.

    With beta = 1 - alpha in [0, 1), v_k = beta^k v_0 + sum_i alpha beta^(k-1-i) K_v u_i is
    a convex combination of v_0 and K_v u_i, so |v_k| <= beta^k |v_0| + (1 - beta^k) K_v
    |u|_max, where |u|_max is the largest horizontal norm in the input box. Summing
    T_s |v_k| over k < j bounds |p_j| for every admissible input sequence.

    The ground models move at most T_s |v_k| per step too (the arc is no longer than its
    chord's speed times T_s), with |u|_max the largest speed reference: the same bound.
    This bounds the body origin; a footprint adds its reach (Covering.reach_m).
    """
    m = config.model
    n = config.horizon_steps
    beta = 1.0 - m.sample_time_s / m.time_constant_s
    if m.is_ground:
        box = m.ackermann if m.kind is ModelKind.ACKERMANN else m.diff_drive
        umax = max(-box.speed_min_mps, box.speed_max_mps)
    else:
        lo, hi = config.limits.lower, config.limits.upper
        umax = float(np.hypot(max(-lo[0], hi[0]), max(-lo[1], hi[1])))
    v0 = float(np.hypot(velocity_mps[0], velocity_mps[1]))
    k = np.arange(n)
    bound = beta**k * v0 + (1.0 - beta**k) * m.velocity_gain * umax
    return np.concatenate([[0.0], np.cumsum(m.sample_time_s * bound)])


def _movers(n1: int, positions, distances, f64) -> tuple[np.ndarray, np.ndarray]:
    """Validated (N+1, K, 2) positions and (N+1, K) distances (K = 0 when None)."""
    if positions is None or np.size(positions) == 0:
        if distances is not None and np.size(distances):
            raise ValueError("moving_distance_m given without moving_m")
        return np.zeros((n1, 0, 2)), np.zeros((n1, 0))
    pos = f64(positions)
    if pos.ndim != 3 or pos.shape[0] != n1 or pos.shape[2] != 2:
        raise ValueError(f"moving_m must have shape (N+1, K, 2) = ({n1}, K, 2), got {pos.shape}")
    if distances is None:
        raise ValueError("moving_m needs moving_distance_m (N+1, K)")
    dist = f64(distances)
    if dist.shape != pos.shape[:2]:
        raise ValueError(f"moving_distance_m must have shape {pos.shape[:2]}, got {dist.shape}")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(dist))):
        raise ValueError("moving_m and moving_distance_m must be finite")
    if np.any(dist <= 0.0):
        raise ValueError(f"moving_distance_m must be > 0, got min {float(dist.min())!r}")
    return pos, dist


@functools.lru_cache(maxsize=32)
def _make_model(config) -> MotionModel:
    return make_model(config)


_last_model: list = [(None, None)]  # [(ModelConfig, MotionModel)] of the last lookup


def _model(config) -> MotionModel:
    """The MotionModel of a ModelConfig (cached: a control step builds one Problem and asks
    for its model several times; the identity check spares hashing the frozen config). The
    pair is replaced as one tuple, so threads sharing the module never see a mixed pair."""
    last = _last_model[0]
    if last[0] is config:
        return last[1]
    model = _make_model(config)
    _last_model[0] = (config, model)
    return model


def _sorted_copies(points: np.ndarray, offsets: np.ndarray, limit: np.ndarray):
    """The points shifted by -o_m for every circle offset o_m, sorted by range, and the
    per-step prefix lengths within ``limit`` (N+1,): a circle at p + o_m keeps D from o iff
    p keeps D from o - o_m (omni footprints: the heading does not change)."""
    copies = np.concatenate([points - o for o in offsets]) if points.shape[0] else np.zeros((0, 2))
    ranges = np.hypot(copies[:, 0], copies[:, 1])
    order = np.argsort(ranges, kind="stable")
    return np.ascontiguousarray(copies[order]), np.searchsorted(ranges[order], limit, side="right").astype(np.int64)


@dataclass(frozen=True)
class Problem:
    """One instance of the OCP, in the local frame (origin at the vehicle).

    velocity_mps: v_0, shape (3,) (a ground model: (v_0, 0, 0), its forward speed).
    reference: x_ref = [p_ref (m), v_ref (m/s)], shape (6,). previous_input_mps: u_{-1},
    shape (3,). input_reference_mps: u_ref, shape (3,) (both in the model's input layout,
    pcmpc.models). cloud_m: obstacle points sorted by range, shape (M, 2), after
    pcmpc.cloud.reduce_cloud. distance_m: the clearance d imposed against cloud_m: d_s +
    the reduction spacing (so that d_s holds against every original point), d_s without
    thinning; with a footprint (config.footprint), the clearance of the footprint: every
    covering circle's centre keeps d + rho. step_counts: shape (N+1,), int64; step j is
    checked against cloud_m[:step_counts[j]] only: every other point is farther than
    reach_radii[j] + the footprint's reach + distance_m, so no admissible input brings
    the footprint within distance_m of it (exact).

    Perception's constraints (empty when unused): moving_m (N+1, K, 2), m: K moving
    obstacles' predicted positions at each step's time (row j: t + j T_s, local frame);
    moving_distance_m (N+1, K), m: the distance the footprint keeps from each (d_s +
    extent + uncertainty). unknown_m (A, 2), m: points on the boundary of unobserved
    space, sorted by range and culled like the cloud (unknown_counts (N+1,)), kept at
    unknown_distance_m by every circle centre (no footprint radius: docs/design.md).
    Constrained steps as for the cloud (j >= 2). channels: a ground model's lagged state
    at the start (v m/s, w rad/s or delta rad), shape (2,); omni: shape (0,).
    Arrays are trusted (validated by the controller at the API boundary).
    """

    config: ControllerConfig
    velocity_mps: np.ndarray
    reference: np.ndarray
    previous_input_mps: np.ndarray
    input_reference_mps: np.ndarray
    cloud_m: np.ndarray
    step_counts: np.ndarray
    distance_m: float
    moving_m: np.ndarray
    moving_distance_m: np.ndarray
    unknown_m: np.ndarray
    unknown_counts: np.ndarray
    unknown_distance_m: float
    channels: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: the cost-to-go beyond the horizon (pcmpc.costtogo; NO_TERMINAL: none); a ground
    #: model's is evaluated at the body origin p_N (pcmpc.ground_terminal)
    terminal: TerminalField = NO_TERMINAL
    #: a ground model's terminal heading term [w_h, phi (rad)]: w_h sin^2((theta_N - phi) / 2)
    #: (pcmpc.ground_terminal; w_h = 0: none; omni ignores it)
    terminal_heading: np.ndarray = field(default_factory=lambda: NO_HEADING.copy())
    #: omni with a footprint off the origin: (cloud, counts, movers, mover distances, aux,
    #: aux counts) shifted per circle, what the kernels constrain (see _sorted_copies)
    _copies: tuple | None = field(default=None, repr=False, compare=False)

    @classmethod
    def build(
        cls,
        config: ControllerConfig,
        velocity_mps,
        reference,
        cloud_m,
        previous_input_mps=None,
        input_reference_mps=None,
        *,
        moving_m=None,
        moving_distance_m=None,
        unknown_m=None,
        unknown_distance_m: float = 0.0,
        point_spacing_m: float = 0.0,
        channels=None,
    ) -> "Problem":
        """Build from array-likes: reference of shape (6,) or (3,) (zero velocity), cloud (M, 2);
        optional moving obstacles ((N+1, K, 2) positions with (N+1, K) distances) and
        unknown-space boundary points ((A, 2) with unknown_distance_m > 0). point_spacing_m:
        the spacing of a net that already thinned cloud_m upstream (perception's memory):
        added to the constraint distance so that d_s still holds against every original
        point (triangle inequality over both nets). channels: a ground model's (v, s) at
        the start (default: v = velocity_mps[0], s = 0)."""
        f64 = lambda x: np.ascontiguousarray(np.asarray(x, dtype=float))  # noqa: E731
        ref = f64(reference).reshape(-1)
        if ref.shape == (3,):
            ref = np.concatenate([ref, np.zeros(3)])
        v0 = f64(velocity_mps).reshape(3)
        model = _model(config.model)
        ch = np.zeros(0)
        if model.is_ground:
            ch = model.channels(v0, None, None) if channels is None else f64(channels).reshape(2)
            if not np.all(np.isfinite(ch)):
                raise ValueError(f"channels must be finite, got {ch.tolist()}")
            v0 = np.array([ch[0], 0.0, 0.0])
        cover = config.footprint.covering
        rho = cover.radius_m
        reach_o = cover.reach_m - rho  # the farthest circle centre from the body origin
        cloud = f64(cloud_m).reshape(-1, 2) if np.size(cloud_m) else np.zeros((0, 2))
        spacing = config.cloud.reduction_spacing_m
        distance = constraint_distance_m(config) + float(point_spacing_m)
        radii = reach_radii(config, v0)
        # A tiny relative margin absorbs rounding in |o| and in the bound itself.
        limit = (radii + reach_o + distance + rho) * (1.0 + 1e-9) + 1e-12
        cloud, ranges = reduce_cloud(cloud, float(limit[-1]), spacing)
        counts = np.searchsorted(ranges, limit, side="right").astype(np.int64)
        n1 = config.horizon_steps + 1
        movers, mdist = _movers(n1, moving_m, moving_distance_m, f64)
        aux = f64(unknown_m).reshape(-1, 2) if unknown_m is not None and np.size(unknown_m) else np.zeros((0, 2))
        da = float(unknown_distance_m)
        if aux.shape[0]:
            if not (np.isfinite(da) and da > 0.0):
                raise ValueError(f"unknown_distance_m must be > 0 with unknown points, got {unknown_distance_m!r}")
            if not np.all(np.isfinite(aux)):
                raise ValueError("unknown_m must be finite")
            alimit = (radii + reach_o + da) * (1.0 + 1e-9) + 1e-12
            aux, aranges = reduce_cloud(aux, float(alimit[-1]), 0.0)
            acounts = np.searchsorted(aranges, alimit, side="right").astype(np.int64)
        else:
            acounts = np.zeros(n1, dtype=np.int64)
        copies = None
        if not model.is_ground and reach_o > 0.0:
            offs = cover.offsets_m
            ck, nk = _sorted_copies(cloud, offs, (radii + distance + rho) * (1.0 + 1e-9) + 1e-12)
            ak, ank = _sorted_copies(aux, offs, (radii + da) * (1.0 + 1e-9) + 1e-12)
            mk = np.ascontiguousarray(np.concatenate([movers - o for o in offs], axis=1))
            copies = (ck, nk, mk, np.ascontiguousarray(np.tile(mdist + rho, (1, offs.shape[0]))), ak, ank)
        return cls(
            config=config,
            velocity_mps=v0,
            reference=ref,
            previous_input_mps=np.zeros(3) if previous_input_mps is None else f64(previous_input_mps).reshape(3),
            input_reference_mps=np.zeros(3) if input_reference_mps is None else f64(input_reference_mps).reshape(3),
            cloud_m=cloud,
            step_counts=counts,
            distance_m=distance,
            moving_m=movers,
            moving_distance_m=mdist,
            unknown_m=aux,
            unknown_counts=acounts,
            unknown_distance_m=da if aux.shape[0] else 0.0,
            channels=ch,
            _copies=copies,
        )

    # ---- model and footprint ----------------------------------------------------------
    @property
    def horizon_steps(self) -> int:
        return self.config.horizon_steps

    @property
    def model(self) -> MotionModel:
        """The motion model (pcmpc.models) of config.model."""
        return _model(self.config.model)

    @property
    def covering(self) -> Covering:
        """The footprint's covering circles (config.footprint.covering)."""
        return self.config.footprint.covering

    @property
    def kernel_rows(self) -> int:
        """Rows of the neighbour lists and ALM multipliers the kernels index: (N+1) per
        footprint circle for the ground models, N+1 for omni."""
        n1 = self.horizon_steps + 1
        return n1 * self.covering.count if self.config.model.is_ground else n1

    @property
    def kernel_points(self) -> tuple[int, int]:
        """(cloud, auxiliary) points the kernels see (omni footprints: the shifted copies)."""
        if self._copies is not None:
            return self._copies[0].shape[0], self._copies[4].shape[0]
        return self.cloud_m.shape[0], self.unknown_m.shape[0]

    def input_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (3,): one step's input box (omni: config.limits; a ground
        model: its own, pcmpc.models)."""
        return self.model.input_box(self.config.limits)

    # ---- kernel form ----------------------------------------------------------------
    @property
    def dyn(self) -> np.ndarray:
        """[T_s (s), alpha = T_s / tau, K_v], the model as the omni kernels take it."""
        m = self.config.model
        return np.array([m.sample_time_s, m.sample_time_s / m.time_constant_s, m.velocity_gain])

    def kernel_data(self, lower: np.ndarray | None = None, upper: np.ndarray | None = None):
        """This instance as the kernels take it: an OcpData (omni) or GroundOcpData bundle
        (see pcmpc.kernel_data); the footprint's covering radius is added to the cloud's
        and the movers' distances here.

        lower, upper: the input box per flat entry (3N,), if the caller caches them (they
        depend on the configuration only); default: tiled from ``input_box``.
        """
        n = self.horizon_steps
        if lower is None or upper is None:
            lo, hi = self.input_box()
            lower = np.tile(lo, n)
            upper = np.tile(hi, n)
        w = self.config.weights
        rho = self.config.footprint.covering.radius_m
        if self.config.model.is_ground:
            model = self.model
            return GroundOcpData(
                x0=model.initial_state(self.channels),
                params=model.kernel_params,
                offsets=self.covering.offsets_m,
                xref=self.reference,
                uref=self.input_reference_mps,
                uprev=self.previous_input_mps,
                qx=w.state_matrix,
                qu=w.input_matrix,
                qdu=w.input_rate_matrix,
                lo=lower,
                hi=upper,
                cloud=self.cloud_m,
                counts=self.step_counts,
                distance_m=float(self.distance_m + rho),
                movers=self.moving_m,
                mover_distance_m=self.moving_distance_m + rho if rho else self.moving_distance_m,
                aux=self.unknown_m,
                aux_counts=self.unknown_counts,
                aux_distance_m=float(self.unknown_distance_m),
                terminal_excess=self.terminal.excess,
                terminal_meta=self.terminal.meta,
                terminal_heading=self.terminal_heading,
            )
        if self._copies is not None:
            cloud, counts, movers, mdist, aux, acounts = self._copies
        else:
            cloud, counts, movers, aux, acounts = (self.cloud_m, self.step_counts, self.moving_m, self.unknown_m,
                                                   self.unknown_counts)
            mdist = self.moving_distance_m + rho if rho else self.moving_distance_m
        return OcpData(
            v0=self.velocity_mps,
            xref=self.reference,
            uref=self.input_reference_mps,
            uprev=self.previous_input_mps,
            qx=w.state_matrix,
            qu=w.input_matrix,
            qdu=w.input_rate_matrix,
            dyn=self.dyn,
            lo=lower,
            hi=upper,
            cloud=cloud,
            counts=counts,
            distance_m=float(self.distance_m + rho) if rho else float(self.distance_m),
            movers=movers,
            mover_distance_m=mdist,
            aux=aux,
            aux_counts=acounts,
            aux_distance_m=float(self.unknown_distance_m),
            terminal_excess=self.terminal.excess,
            terminal_meta=self.terminal.meta,
        )

    # ---- evaluation helpers (allocate; for tests, reporting, reference solvers) ------
    def _eval(self, u: np.ndarray, penalty: float, multipliers: np.ndarray | None):
        n = self.horizon_steps
        u = np.ascontiguousarray(np.asarray(u, dtype=float).reshape(3 * n))
        grad = np.zeros(3 * n)
        use_y = multipliers is not None
        y = np.ascontiguousarray(multipliers, dtype=float) if use_y else NO_MULTIPLIERS
        ocp = self.kernel_data()
        d2 = ocp.distance_m**2
        gs = 0.5 / ocp.distance_m
        r_active2 = d2 + (float(y.max()) / (penalty * gs) if use_y and y.size else 0.0)
        pen = Penalty(float(penalty), y, use_y, r_active2 * (1 + 1e-12) + 1e-12, 0.0)
        m, a = self.kernel_points
        if self.model.is_ground:
            k = self.covering.count
            lists = NeighbourLists.create(n, m, a, rows=self.kernel_rows)
            f, pen_term, _ = ground_cost_grad_kernel(u, ocp, pen, lists, grad, GroundRollout.create(n, k), True)
        else:
            lists = NeighbourLists.create(n, m, a)
            f, pen_term, _ = cost_grad_kernel(u, ocp, pen, lists, grad, Rollout.create(n), True)
        return f, pen_term, grad.reshape(n, 3)

    def cost(self, u: np.ndarray) -> float:
        """f(u): the paper's cost (3) without safety terms."""
        return self._eval(u, 1.0, None)[0]

    def penalized(self, u: np.ndarray, penalty: float, multipliers: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """psi(u) = f(u) + penalty/ALM term, and its gradient, shape (N, 3).

        multipliers: ALM multipliers, shape (kernel_rows, M) with M the kernels' points
        (``kernel_points``; for omni without a footprint (N+1, M) in the order of cloud_m),
        or None.
        """
        f, pen, g = self._eval(u, penalty, multipliers)
        return f + pen, g

    def trajectory(self, u: np.ndarray) -> Trajectory:
        """The prediction of u (N, 3) (pcmpc.models.Trajectory: positions, velocities,
        headings, model states; row 0 the current state)."""
        if self.model.is_ground:
            return self.model.rollout(self.velocity_mps, self.channels, u)
        P, V = self.predict(u)
        return Trajectory(P, V, np.zeros(P.shape[0]), np.hstack([P, V]))

    def predict(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted local positions and velocities, each (N + 1, 3), row 0 the current state
        (a ground model's velocity: the planar vector (v cos theta, v sin theta, 0))."""
        if self.model.is_ground:
            tr = self.trajectory(u)
            return tr.positions_m, tr.velocities_mps
        n = self.horizon_steps
        u = np.ascontiguousarray(np.asarray(u, dtype=float).reshape(3 * n))
        P = np.zeros((n + 1, 3))
        V = np.zeros((n + 1, 3))
        rollout_kernel(u, self.velocity_mps, self.dyn, P, V)
        return P, V

    def circle_positions(self, P: np.ndarray, headings: np.ndarray | None = None) -> list[np.ndarray]:
        """The footprint's circle centres along a prediction, one (N+1, 3) array per circle
        (z = 0; for the point footprint the positions P themselves). headings (N+1,) rad:
        the body's heading per step (None: 0, the omni model's)."""
        cover = self.covering
        if not cover.offsets_m.any():
            return [P]
        h = np.zeros(P.shape[0]) if headings is None else np.asarray(headings, dtype=float)
        centres = cover.centres(P, h)
        out = []
        for m in range(cover.count):
            Pm = np.zeros((P.shape[0], 3))
            Pm[:, :2] = centres[:, m, :]
            out.append(Pm)
        return out

    def max_violation_m(self, u: np.ndarray, cloud_m: np.ndarray | None = None, distance_m: float | None = None) -> float:
        """max(0, d - the footprint's horizontal distance) over constrained steps j >= 2, metres
        (and the moving-obstacle and unknown-space violations, which cloud_m / distance_m do
        not change).

        cloud_m: check against every point of another cloud (e.g. the unreduced one);
        default: this problem's (reduced) cloud. distance_m: d; default this problem's
        constraint distance (use config.safety.distance_m against an original cloud).
        """
        tr = self.trajectory(u)
        rows = self.circle_positions(tr.positions_m, tr.headings_rad)
        _, unseen, predicted = self._extra_at(rows)
        extra = max(unseen.max(initial=0.0), predicted.max(initial=0.0))
        if cloud_m is None:
            cloud, counts = self.cloud_m, self.step_counts
        else:
            cloud = np.ascontiguousarray(np.asarray(cloud_m, dtype=float).reshape(-1, 2))
            counts = np.full(tr.positions_m.shape[0], cloud.shape[0], dtype=np.int64)
        if cloud.shape[0] == 0:
            return float(extra)
        d = (self.distance_m if distance_m is None else float(distance_m)) + self.covering.radius_m
        worst = 0.0
        for Pm in rows:
            r2 = step_min_r2_kernel(Pm, cloud, counts, FIRST_CONSTRAINED_STEP,
                                    np.empty(Pm.shape[0] - FIRST_CONSTRAINED_STEP))
            worst = max(worst, d - float(np.sqrt(r2)))
        return max(0.0, worst, float(extra))

    def _extra_at(self, rows: list[np.ndarray]) -> tuple[None, np.ndarray, np.ndarray]:
        """Per constrained step, the (unseen, predicted) violations over the circles' rows."""
        j0 = FIRST_CONSTRAINED_STEP
        unseen = np.zeros(self.horizon_steps + 1 - j0)
        predicted = np.zeros_like(unseen)
        if self.unknown_m.shape[0]:
            w = self.config.weights
            # The omni bundle type (one compiled kernel), with the original points.
            aux_only = OcpData(self.velocity_mps, self.reference, self.input_reference_mps, self.previous_input_mps,
                               w.state_matrix, w.input_matrix, w.input_rate_matrix, self.dyn, np.zeros(0),
                               np.zeros(0), self.cloud_m, self.step_counts, float(self.distance_m),
                               self.moving_m[:, :0], self.moving_distance_m[:, :0], self.unknown_m,
                               self.unknown_counts, float(self.unknown_distance_m), NO_TERMINAL.excess,
                               NO_TERMINAL.meta)
            out = np.zeros_like(unseen)
            for Pm in rows:
                extra_violations_kernel(Pm, aux_only, j0, out)
                unseen = np.maximum(unseen, out)
        if self.moving_m.shape[1]:
            rho = float(self.covering.radius_m)
            for Pm in rows:
                step_mover_excess_kernel(Pm, self.moving_m, self.moving_distance_m, rho, j0, predicted)
        return None, unseen, predicted

    def step_violations_split_m(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per constrained step j = 2..N, (static, unseen, predicted) violations, each
        (N - 1,), m: static = against the cloud points at d; unseen = against the
        unknown-space boundary points at their clearance; predicted = against the moving
        obstacles' predicted positions (every footprint circle)."""
        tr = self.trajectory(u)
        return self.violations_at(tr.positions_m, tr.headings_rad)

    def violations_at(self, P: np.ndarray, headings: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``step_violations_split_m`` for predicted positions P (N+1, 3) (and headings (N+1,),
        rad; None: 0) already computed."""
        j0 = FIRST_CONSTRAINED_STEP
        rows = self.circle_positions(P, headings)
        d = self.distance_m + self.covering.radius_m
        static = None
        r2 = np.empty(self.horizon_steps + 1 - j0)
        for Pm in rows:
            step_min_r2_kernel(Pm, self.cloud_m, self.step_counts, j0, r2)
            s = np.maximum(0.0, d - np.sqrt(r2))
            static = s if static is None else np.maximum(static, s)
        _, unseen, predicted = self._extra_at(rows)
        return static, np.maximum(0.0, unseen), np.maximum(0.0, predicted)

    def step_violations_m(self, u: np.ndarray) -> np.ndarray:
        """Per constrained step j = 2..N, the largest violation max(0, d - distance to the
        nearest point), also of the moving-obstacle and unknown-space distances, (N - 1,), m."""
        static, unseen, predicted = self.step_violations_split_m(u)
        return np.maximum(np.maximum(static, unseen), predicted)

    def initial_step_violation_m(self) -> float:
        """Violation of the constraint distance at p_1 (omni: T_s v_0; every model: the
        footprint at step 1), which no input can change (m)."""
        if self.cloud_m.shape[0] == 0:
            return 0.0
        if not self.model.is_ground and self.covering.is_point:
            p1 = self.config.model.sample_time_s * self.velocity_mps[:2]
            r = np.sqrt(((self.cloud_m - p1) ** 2).sum(axis=1).min())
            return max(0.0, self.distance_m - float(r))
        tr = self.trajectory(np.zeros((self.horizon_steps, 3)))
        rows = self.circle_positions(tr.positions_m[:2], tr.headings_rad[:2])
        r = min(float(np.sqrt(((self.cloud_m - Pm[1, :2]) ** 2).sum(axis=1).min())) for Pm in rows)
        return max(0.0, self.distance_m + self.covering.radius_m - r)
