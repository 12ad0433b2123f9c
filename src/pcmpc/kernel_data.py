"""The named bundles the compiled kernels take, instead of dozens of positional arrays.

Each bundle is a ``typing.NamedTuple`` of arrays and scalars: numba passes it into a
kernel as one argument (a struct), fields are read by name (``ocp.cloud``), and kernels
that take bundles stay cacheable on disk. Every physical quantity enters in one form:
the constraint distance is ``OcpData.distance_m`` (d, metres); the kernels derive
d^2 and the constraint scale 1 / (2 d) from it where they use them.

Bundles (shapes with N = horizon steps, M = cloud points):

* :class:`OcpData` — one problem instance, read only (built by ``Problem.kernel_data``).
* :class:`Penalty` — the penalty / multiplier state of one inner solve (rebuilt by the
  outer loop whenever c or y changes) and the neighbour-list radii that follow from it.
* :class:`NeighbourLists` — per-step lists of the points near each predicted position
  (exact active-pair bookkeeping, see ``problem.cost_grad_kernel``).
* :class:`Rollout` — the rollout and adjoint work arrays.
* :class:`NewtonWork`, :class:`LbfgsWork` — the direction methods' work arrays.
* :class:`SolverWork` — everything a solve writes, allocated once per solver.
* :class:`OuterSettings` — the solver settings in kernel form.
* :class:`GroundOcpData`, :class:`GroundRollout`, :class:`GroundNewtonWork` — the same
  roles for the ground models (diff_drive, ackermann; K = footprint circles). The solver
  kernels are shared: they reach the model-specific kernels through the compile-time
  dispatch of ``solver.dispatch`` on the bundle's class, so the omni bundles and the
  omni code are exactly as before.

Mutable state lives in arrays (the tuples themselves are immutable); the solver's
counters are an int64 array indexed by the named constants of ``solver.common``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "OcpData",
    "Penalty",
    "NeighbourLists",
    "Rollout",
    "NewtonWork",
    "LbfgsWork",
    "SolverWork",
    "OuterSettings",
    "GroundOcpData",
    "GroundRollout",
    "GroundNewtonWork",
    "AUGMENTED_STATE_SIZE",
    "GROUND_AUGMENTED_STATE_SIZE",
    "NO_MULTIPLIERS",
]

#: size of the Riccati recursion's augmented state (dp, dv, du_prev)
AUGMENTED_STATE_SIZE = 9
#: the ground models' augmented state (dx (5), du_prev (2))
GROUND_AUGMENTED_STATE_SIZE = 7


class OcpData(NamedTuple):
    """One OCP instance in kernel form (local frame; see ``problem.Problem``).

    v0 (3,) m/s: current velocity. xref (6,): [p_ref (m), v_ref (m/s)]. uref (3,),
    uprev (3,) m/s: input reference and last applied input. qx (6, 6), qu (3, 3),
    qdu (3, 3): cost weights (f = sum e^T Q e). dyn (3,): [T_s (s), alpha = T_s / tau,
    K_v]. lo, hi (3N,) m/s: the input box per flat entry. cloud (M, 2) m: points sorted
    by range. counts (N+1,) int64: step j only looks at cloud[:counts[j]].
    distance_m: the constraint distance d (m), d_s plus the reduction spacing (with a
    footprint, plus its covering radius; the cloud is then the points shifted by -o_m per
    circle: omni's body frame does not turn, see docs/design.md "Footprints").

    Time-varying and auxiliary constraints (perception; empty arrays when unused):
    movers (N+1, K, 2) m: each tracked moving obstacle's predicted position at step j's
    time (row j: t + j T_s); mover_distance_m (N+1, K) m: the distance p_j must keep from
    it (d_s + its extent + its position uncertainty at that time). aux (A, 2) m: points
    kept at aux_distance_m (the boundary of unobserved space), sorted by range;
    aux_counts (N+1,) int64: step j only looks at aux[:aux_counts[j]] (exact culling as
    for the cloud). All pairs of these two sets use the pure penalty (no multipliers).

    Cost-to-go (pcmpc.costtogo; a placeholder with weight 0 when unused): terminal_excess
    (ny, nx) m: the excess D - E of the distance to the goal around the obstacles over the
    straight one, at grid nodes; terminal_meta (4,): [x, y of node (0, 0) (m), cell (m),
    weight w]; the cost adds w (D - E)(p_N)^2.
    """

    v0: np.ndarray
    xref: np.ndarray
    uref: np.ndarray
    uprev: np.ndarray
    qx: np.ndarray
    qu: np.ndarray
    qdu: np.ndarray
    dyn: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    cloud: np.ndarray
    counts: np.ndarray
    distance_m: float
    movers: np.ndarray
    mover_distance_m: np.ndarray
    aux: np.ndarray
    aux_counts: np.ndarray
    aux_distance_m: float
    terminal_excess: np.ndarray
    terminal_meta: np.ndarray


class Penalty(NamedTuple):
    """Penalty / augmented-Lagrangian state of one inner solve.

    c: penalty weight (1/m^2 scale: the term is (1 / 2c) max(0, c g + y)^2 with g in m).
    y (N+1, M): multipliers, read only when use_y (else a (1, 1) placeholder).
    r_list2 (m^2): squared radius of the neighbour lists; margin2 (m^2): squared distance
    an anchor may move before its list is rebuilt (0: rebuild at every evaluation).
    """

    c: float
    y: np.ndarray
    use_y: bool
    r_list2: float
    margin2: float


#: the (1, 1) placeholder for ``Penalty.y`` when no multipliers are used
NO_MULTIPLIERS = np.zeros((1, 1))


class NeighbourLists(NamedTuple):
    """idx (rows, capacity) int32: per step (ground models: per step and footprint circle,
    row j K + m), indices into the cloud; meta (rows, 3):
    [anchor x, anchor y, count] (count < 0: invalid, rebuilt at the next use). aux_idx,
    aux_meta: the same for the auxiliary points (OcpData.aux)."""

    idx: np.ndarray
    meta: np.ndarray
    aux_idx: np.ndarray
    aux_meta: np.ndarray

    @classmethod
    def create(cls, horizon_steps: int, capacity: int, aux_capacity: int = 1, rows: int | None = None) -> "NeighbourLists":
        """Fresh, invalid lists for up to ``capacity`` cloud and ``aux_capacity`` auxiliary
        points per step; ``rows`` lists (default N+1: one per step; the ground models keep
        one per step and footprint circle)."""
        r = horizon_steps + 1 if rows is None else int(rows)
        meta = np.zeros((r, 3))
        meta[:, 2] = -1.0
        return cls(np.zeros((r, max(1, capacity)), dtype=np.int32), meta,
                   np.zeros((r, max(1, aux_capacity)), dtype=np.int32), meta.copy())


class Rollout(NamedTuple):
    """P, V (N+1, 3): predicted positions (m) and velocities (m/s); LP, LV (N+1, 3): the
    adjoint (co-states) of the gradient sweep, also used as scratch by the step cap."""

    P: np.ndarray
    V: np.ndarray
    LP: np.ndarray
    LV: np.ndarray

    @classmethod
    def create(cls, horizon_steps: int) -> "Rollout":
        return cls(*(np.zeros((horizon_steps + 1, 3)) for _ in range(4)))


class NewtonWork(NamedTuple):
    """Work arrays of the structured Newton directions (solver.directions.newton).

    H2 (N+1, 2, 2, 2): per step, [Gauss-Newton, curvature] 2 x 2 position Hessians of the
    safety term; gain (N, 3, 9) and feed (N, 3): the Riccati feedback; Pm (2, 9, 9) and
    pv (2, 9): value-function matrix and vector (double buffer); scratch (3, 9, 9);
    free (3N,) 1.0 where the input component is free; s (10,): s[:9] the forward-pass
    state, s[9] the curvature weight theta of the last direction (next start: twice it).
    """

    H2: np.ndarray
    gain: np.ndarray
    feed: np.ndarray
    Pm: np.ndarray
    pv: np.ndarray
    scratch: np.ndarray
    free: np.ndarray
    s: np.ndarray

    @classmethod
    def create(cls, horizon_steps: int) -> "NewtonWork":
        n = int(horizon_steps)
        ns = AUGMENTED_STATE_SIZE
        s = np.zeros(ns + 1)
        s[ns] = 1.0
        return cls(
            H2=np.zeros((n + 1, 2, 2, 2)),
            gain=np.zeros((n, 3, ns)),
            feed=np.zeros((n, 3)),
            Pm=np.zeros((2, ns, ns)),
            pv=np.zeros((2, ns)),
            scratch=np.zeros((3, ns, ns)),
            free=np.zeros(3 * n),
            s=s,
        )


class LbfgsWork(NamedTuple):
    """L-BFGS memory: S, Y (memory, 3N) the pairs (memory 0: (0, 3N)); rho, alpha (>= 1,)."""

    S: np.ndarray
    Y: np.ndarray
    rho: np.ndarray
    alpha: np.ndarray

    @classmethod
    def create(cls, memory: int, n: int) -> "LbfgsWork":
        mem = max(1, int(memory))
        rows = mem if memory > 0 else 0
        return cls(np.zeros((mem, n))[:rows], np.zeros((mem, n))[:rows], np.zeros(mem), np.zeros(mem))


class SolverWork(NamedTuple):
    """Everything one solve writes (allocated once per solver, reused every step).

    W (rows, 3N): the inner solver's vectors (rows = solver.panoc.WORK_ROWS); grad,
    best (3N,): gradient and the best safe iterate of the outer loop; r2_steps (N - 1,):
    per-step squared distances of the violation check. The rest: see their classes.
    """

    W: np.ndarray
    grad: np.ndarray
    best: np.ndarray
    r2_steps: np.ndarray
    rollout: Rollout
    lists: NeighbourLists
    newton: NewtonWork
    lbfgs: LbfgsWork


class OuterSettings(NamedTuple):
    """SolverConfig in kernel form (see config.SolverConfig for meaning and units).

    direction: solver.directions code; inner: solver.common INNER_* code.
    """

    tolerance: float
    initial_tolerance: float
    tolerance_update_factor: float
    constraint_tolerance_m: float
    initial_penalty: float
    penalty_update_factor: float
    max_penalty: float
    neighbor_margin_m: float
    max_inner_iterations: int
    max_outer_iterations: int
    direction: int
    inner: int


class GroundOcpData(NamedTuple):
    """One OCP instance of a ground model (diff_drive, ackermann) in kernel form.

    x0 (5,): the initial state (0, 0, 0, v_0, s_0) (local frame). params: the model
    (models._unicycle P_* layout). offsets (K, 2) m: the footprint's covering circle
    centres in the body frame. The other fields as in OcpData, with the footprint's
    covering radius already added to distance_m and mover_distance_m (every circle centre
    keeps them); counts cull for the farthest circle. xref (6,) weighs [p (m), the planar
    velocity vector (v cos theta, v sin theta, 0)]; inputs (3N,) = (v_ref, s_ref, 0) per
    step, lo = hi = 0 on the third slot.

    Terminal terms (pcmpc.ground_terminal; weight 0 when unused): terminal_excess,
    terminal_meta as in OcpData (the cost adds w X(p_N)^2 at the body origin p_N);
    terminal_heading (2,): [w_h, phi (rad)], the cost adds w_h sin^2((theta_N - phi) / 2).
    """

    x0: np.ndarray
    params: np.ndarray
    offsets: np.ndarray
    xref: np.ndarray
    uref: np.ndarray
    uprev: np.ndarray
    qx: np.ndarray
    qu: np.ndarray
    qdu: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    cloud: np.ndarray
    counts: np.ndarray
    distance_m: float
    movers: np.ndarray
    mover_distance_m: np.ndarray
    aux: np.ndarray
    aux_counts: np.ndarray
    aux_distance_m: float
    terminal_excess: np.ndarray
    terminal_meta: np.ndarray
    terminal_heading: np.ndarray


class GroundRollout(NamedTuple):
    """X (N+1, 5): the rollout; L (N+1, 5): the adjoint; J (N, 8): the step Jacobians at the
    rollout (models._unicycle JAC layout); C, DC (N+1, K, 2): circle centres and their
    derivative w.r.t. the heading; DX (N+1, 5): the step cap's linearised state change."""

    X: np.ndarray
    L: np.ndarray
    J: np.ndarray
    C: np.ndarray
    DC: np.ndarray
    DX: np.ndarray

    @classmethod
    def create(cls, horizon_steps: int, circles: int) -> "GroundRollout":
        n, k = int(horizon_steps), max(1, int(circles))
        return cls(np.zeros((n + 1, 5)), np.zeros((n + 1, 5)), np.zeros((n, 8)), np.zeros((n + 1, k, 2)),
                   np.zeros((n + 1, k, 2)), np.zeros((n + 1, 5)))


class GroundNewtonWork(NamedTuple):
    """Work of the ground models' Gauss-Newton direction (solver.directions.ground).

    Hx (N+1, 5, 5): per step the Gauss-Newton Hessian of the state cost and the safety
    terms w.r.t. x_j; Hu (N, 2), Sx (N, 2): the rate-limit penalty's input diagonal and
    its cross term between input c and state 3 + c; gain (N, 2, 7), feed (N, 2), Pm
    (2, 7, 7), pv (2, 7), scratch (4, 7, 7): the Riccati recursion; free (3N,) as in
    NewtonWork; s (8,): s[:7] the forward-pass state (s[7] unused, NewtonWork's layout).
    """

    Hx: np.ndarray
    Hu: np.ndarray
    Sx: np.ndarray
    gain: np.ndarray
    feed: np.ndarray
    Pm: np.ndarray
    pv: np.ndarray
    scratch: np.ndarray
    free: np.ndarray
    s: np.ndarray

    @classmethod
    def create(cls, horizon_steps: int) -> "GroundNewtonWork":
        n = int(horizon_steps)
        ns = GROUND_AUGMENTED_STATE_SIZE
        return cls(
            Hx=np.zeros((n + 1, 5, 5)), Hu=np.zeros((n, 2)), Sx=np.zeros((n, 2)),
            gain=np.zeros((n, 2, ns)), feed=np.zeros((n, 2)), Pm=np.zeros((2, ns, ns)), pv=np.zeros((2, ns)),
            scratch=np.zeros((4, ns, ns)), free=np.zeros(3 * n), s=np.zeros(ns + 1),
        )
