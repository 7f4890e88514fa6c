"""Thrust allocation of the BlueROV2 Heavy: body wrench tau (6) -> 8 thruster forces f -> commands V in [-1, 1].

    tau = T f                     T (6 x 8) configuration matrix, columns [e_i; r_i x e_i] (Fossen 2021, Eq. 11.4),
                                  computed by rov_sim.thrusters.configuration_matrix from the geometry table
    V_i = F^-1(f_i)               inverse of the static T200 map F(V) (von Benzon et al. 2022, Eq. 18), the rising
                                  branch |V| <= V* ~ 0.9717, as rov_sim.thrusters.command_from_thrust
    tau_achieved = T F(V)         the wrench the (saturated) commands actually ask for (static map, no lag)

Methods
  ``pinv``     the paper's: f = T^+ tau (minimum-norm least squares), then V = F^-1(f) saturated: a request
               beyond the peak thrust F(V*) ~ 30.62 N gives |V| = 1 (F(1) = 30.4 N), exactly as
               command_from_thrust; the other thrusters keep their share, so the wrench direction is distorted.
  ``bounded``  saturation-aware: min_f ||W^(1/2) (T f - tau)||^2 subject to |f_i| <= F(1), and among the
               minimisers (T has a 2-dimensional null space) the one of least ||f||, like the pseudo-inverse.
               If T^+ tau is inside the box and gives tau (the healthy thrusters span all six DOFs) it is
               returned unchanged (identical to ``pinv``); otherwise the lexicographic solver below with one level
               of six rows. A thruster at its bound is commanded |V| = 1: F(1) = f_max is exactly its force, and
               saturation shows as |V| = 1 in the commands, the same convention as command_from_thrust.
               Weights W (default): each DOF normalised by the largest wrench the thrusters can give in that DOF
               alone (sum_i |T_ji| f_max: ~86 N surge/sway, ~122 N heave, ~34 / ~19 / ~23 N m roll/pitch/yaw),
               so a wrench error is measured in fractions of each DOF's authority (a plain N vs N m sum would
               sacrifice attitude moments to force errors).
  ``priority`` (default) attitude first under saturation, exactly: roll and pitch get the least error the box
               allows (in W's norm), heave and yaw the least error given that, surge and sway the least given
               both, then the least ||f|| (PRIORITY_LEVELS): a lexicographic box-constrained least squares
               (Kanoun et al. 2011, Escande et al. 2014; the priority allocation of Johansen & Fossen 2013,
               "Control allocation - a survey", Automatica 49(5), solved without weights). Feasible demands give
               tau exactly (T^+ tau when that is in the box). Why: the horizontal thrusters act 8.5 cm below the
               CG and the restoring arm is 1 cm, so a surge/sway demand served at the cost of the vertical
               thrusters' roll/pitch moments rolls the vehicle over; translation can wait, attitude cannot.
               It replaces a QP with weights 1e8 / 1e4 / 1 through its normal equations, which kept roll/pitch
               only to ~1e-4 of authority and amplified round-off: 1e-13 relative changes of tau moved V by up to
               8e-3 (now <= 1.5e-11, rov_dp.allocation.lexicographic explains why).
  Both saturation-aware methods: rov_dp.allocation.lexicographic.solve, a primal active set on the bounds
  (Nocedal & Wright 2006, Alg. 16.3) whose face solves are hierarchical least squares by orthogonal
  transformations (no normal equations, no Tikhonov term: the unmet wrench is exact), in x = f / f_max with each
  level's rows scaled to unit norm (a level's scale does not change its minimisers).
Thruster failures: a mask (8,) or (N, 8), True = failed; pinv re-allocates with the pseudo-inverse of T with the
failed columns removed, bounded and priority with their bounds set to 0. A failed thruster is commanded 0.

Everything is batch-first (tau (N, 6)) and runs in one numba kernel per call, with rov_sim.thrusters' scalar
F and F^-1 (`static_thrust`, `inverse_thrust`: the one implementation of the map, also behind
command_from_thrust). Per call (thread CPU; demands with T^+ tau inside the box / mostly saturating, 0.3-1.5x the
authority): batch 1 ~19 / ~22 us, batch 64 ~36 us / ~165 us (bounded), ~280 us (priority), against the former
weighted QP's ~17 / ~19 us and ~35 / ~142 / ~200 us, measured side by side on a shared 2-core machine.

What the allocation could not give is reported per DOF: Allocation.unmet = tau - tau_achieved.

"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from rov_sim.numba_arrays import kernel_array
from rov_sim.vehicle_params import VehicleParams, load_vehicle
from rov_sim.thrusters import ThrusterModel, inverse_map, inverse_thrust_many, static_thrust
from rov_dp.allocation.lexicographic import face_table, solve, workspace

METHODS = ("priority", "pinv", "bounded")
DEFAULT_METHOD = "priority"
# DOFs of each level of `priority`, highest priority first: roll/pitch, then heave/yaw, then surge/sway
PRIORITY_LEVELS = ((3, 4), (2, 5), (0, 1))


class Allocation(NamedTuple):
    """Result for a batch of N: commands V (N, 8) in [-1, 1], allocated forces f (N, 8) [N] (what the method
    asked each thruster for), thrust = F(V) (N, 8) [N], tau_achieved = T F(V) (N, 6), saturated (N, 8) bool
    (|V| = 1), unmet = tau - tau_achieved (N, 6): the wrench per DOF the thrusters could not give."""
    V: np.ndarray
    f: np.ndarray
    thrust: np.ndarray
    tau_achieved: np.ndarray
    saturated: np.ndarray
    unmet: np.ndarray


@njit(cache=True, fastmath=False)
def _allocate_kernel(TAU, TP, SPAN, T, A, srow, rows, nrows, order, faces, LO, HI, bounded, f_max, c, thr, V, F,
                     THR, ACH, SAT, ITS):
    """Per member: f = T^+ tau (per-member T^+ if TP has N rows); if bounded and T^+ tau is outside the box or
    misses tau (SPAN[m] False: the healthy thrusters do not span all six DOFs, T^+ tau is only least squares), the
    lexicographic box-constrained least squares (rov_dp.allocation.lexicographic.solve, faces = its face_table) in
    x = f / f_max;
    V = F^-1(f), thrust F(V), tau_achieved T F(V), saturated |V| = 1, active-set iterations; written into V, F,
    THR, ACH, SAT, ITS. thr = (v_end, f_peak, table...). Returns False (and writes nothing) if tau holds a
    non-finite value. Three passes: forces of every member, F^-1 of all N x 8 forces in one vectorised call, then
    the thrusts and wrenches; plain 2-D indexing (no per-member array views: each costs reference counting)."""
    N, nt = TAU.shape[0], T.shape[1]
    for n in range(N):
        for j in range(6):
            if not np.isfinite(TAU[n, j]):
                return False
    v_end, f_peak, tv = thr[0], thr[1], thr[2:]
    per_member_tp = TP.shape[0] > 1
    state = np.zeros(nt, dtype=np.int64)
    iw, fw, Af, _, RK, _, Yo, P = workspace(nt, rows.shape[0], rows.shape[1])
    b, x, lo, hi = np.zeros(6), np.zeros(nt), np.zeros(nt), np.zeros(nt)
    for n in range(N):                                    # 1. forces
        m = n if per_member_tp else 0
        inside = SPAN[m]
        for i in range(nt):
            s = 0.0
            for j in range(6):
                s += TP[m, i, j] * TAU[n, j]
            F[n, i] = s
            if s > HI[n, i] + 1e-9 or s < LO[n, i] - 1e-9:
                inside = False
        its = 0
        if bounded and not inside:
            for j in range(6):
                b[j] = srow[j] * TAU[n, j]
            for i in range(nt):
                lo[i], hi[i] = LO[n, i] / f_max, HI[n, i] / f_max
                x[i] = min(max(F[n, i] / f_max, lo[i]), hi[i])
                state[i] = 1 if x[i] >= hi[i] else (-1 if x[i] <= lo[i] else 0)
            its = solve(A, rows, nrows, order, faces, b, lo, hi, x, state, iw, fw, Af, RK, Yo, P)
            for i in range(nt):
                F[n, i] = x[i] * f_max
        ITS[n] = its
    inverse_thrust_many(F.reshape(-1), c, v_end, f_peak, tv, V.reshape(-1))   # 2. V = F^-1(f), all at once
    for n in range(N):                                    # 3. bounds, failures, thrust, wrench
        for j in range(6):
            ACH[n, j] = 0.0
        for i in range(nt):
            fi, lo_i, hi_i = F[n, i], LO[n, i], HI[n, i]
            if hi_i <= 0.0 and lo_i >= 0.0:
                V[n, i] = 0.0                             # failed thruster
            elif bounded and (fi >= hi_i - 1e-9 or fi <= lo_i + 1e-9):
                V[n, i] = 1.0 if fi > 0.0 else -1.0       # at its bound: full command, F(1) = f_max
            v = V[n, i]
            SAT[n, i] = abs(v) >= 1.0
            t = static_thrust(v, c) if hi_i > lo_i else 0.0
            THR[n, i] = t
            for j in range(6):
                ACH[n, j] += T[j, i] * t
    return True


def dof_authority(T: np.ndarray, f_max: float) -> np.ndarray:
    """Largest |tau_j| the thrusters can give in DOF j alone: sum_i |T_ji| f_max (each thruster at full force
    with the sign that helps), (6,). ~86 N surge/sway, ~122 N heave for the BlueROV2 Heavy."""
    return np.abs(np.asarray(T, dtype=float)).sum(axis=1) * float(f_max)


class ThrusterAllocator:
    """tau (N, 6) -> Allocation, batch-first, for one vehicle type.

    method: 'priority' (attitude first, the default), 'pinv' (the paper's) or 'bounded' (saturation-aware);
    weights (6,) of the wrench error inside a level (default 1 / authority^2, see the module docstring; for
    'priority' only their ratios within roll/pitch, heave/yaw and surge/sway matter); failed: thruster-failure
    mask (8,) or (N, 8).
    """

    def __init__(self, params: VehicleParams | None = None, method: str = DEFAULT_METHOD, weights=None, failed=None):
        if method not in METHODS:
            raise ValueError(f"allocation method must be one of {METHODS}, got {method!r}")
        self.params = params if params is not None else load_vehicle()
        model = ThrusterModel(self.params, dt=0.01)   # dt only matters to the thruster dynamics, unused here
        self.method = method
        self.T = np.ascontiguousarray(model.T)
        self.n = model.n
        self.coeffs = np.ascontiguousarray(model.coeffs)
        self.f_max = float(model.f_max)
        self.v_end, self.f_peak, table = inverse_map(self.coeffs)     # ~0.9717 (where F peaks), ~30.62 N
        self._thr = np.concatenate([[self.v_end, self.f_peak], table])
        self._is_bounded = method != "pinv"
        self.authority = dof_authority(self.T, self.f_max)
        w = 1.0 / self.authority ** 2 if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"allocation weights must be 6 positive numbers, got {weights!r}")
        self.weights = w
        self.levels = PRIORITY_LEVELS if method == "priority" else (tuple(range(6)),)
        # rows of the solver: sqrt(w_j) T_j in x = f / f_max, each level scaled so that its largest row has unit
        # norm (scaling a level's objective leaves the lexicographic solution unchanged; the solver's rank
        # tolerance is then one number for every level)
        srow = np.sqrt(w)
        for lev in self.levels:
            srow[list(lev)] /= np.linalg.norm(self.T[list(lev)] * srow[list(lev), None] * self.f_max, axis=1).max()
        self._srow = srow
        self._A = np.ascontiguousarray(self.T * srow[:, None] * self.f_max)
        size = max(len(lev) for lev in self.levels)
        self._rows = np.array([list(lev) + [0] * (size - len(lev)) for lev in self.levels], dtype=np.int64)
        self._nrows = np.array([len(lev) for lev in self.levels], dtype=np.int64)
        self._order = np.array([j for lev in self.levels for j in lev], dtype=np.int64)   # the levels' rows in turn
        # every face's decomposition for the active set; pinv gets empty tables of the same types (one kernel)
        self._faces = face_table(self._A, self._rows, self._nrows) if self._is_bounded else \
            (np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 1, 1, 1)),
             np.zeros((1, 1), dtype=np.int64))
        self._batch = None
        self.set_failed(failed)

    # -- configuration ------------------------------------------------------------------------------------------
    def set_failed(self, failed=None):
        """Thruster-failure mask: None (all healthy), (8,) or (N, 8) bool, True = failed."""
        if failed is None:
            mask = np.zeros((1, self.n), dtype=bool)
        else:
            mask = np.asarray(failed)
            if mask.dtype != bool:
                raise ValueError(f"failed must be a boolean mask, got dtype {mask.dtype}")
            if mask.ndim == 1:
                mask = mask[None]
            if mask.ndim != 2 or mask.shape[1] != self.n:
                raise ValueError(f"failed must have shape ({self.n},) or (N, {self.n}), got {mask.shape}")
        self.failed = mask.copy()
        healthy = ~mask
        Tm = self.T[None] * healthy[:, None, :]              # failed columns removed
        self._TP = np.ascontiguousarray(np.linalg.pinv(Tm))  # (M, 8, 6); rows of failed thrusters are 0
        self._span = np.linalg.matrix_rank(Tm) == 6           # (M,): T T^+ = I, T^+ tau gives tau exactly
        self._hi_rows = np.where(healthy, self.f_max, 0.0)
        self._bounds_for = None

    def _bounds(self, N):
        M = self._hi_rows.shape[0]
        if M not in (1, N):
            raise ValueError(f"failure mask has {M} rows but tau has batch {N}")
        if self._bounds_for != N:
            hi = kernel_array(np.broadcast_to(self._hi_rows, (N, self.n)))   # writable: one kernel type
            self._HI, self._LO = hi, -hi
            self._bounds_for = N
        return self._LO, self._HI

    # -- the allocation ------------------------------------------------------------------------------------------
    def allocate(self, tau) -> Allocation:
        """Allocate body wrenches tau (N, 6) or (6,) [N, N m]; returns arrays with the same leading shape."""
        TAU = kernel_array(tau)          # itself when it already is a C-contiguous float array (the loop's)
        one = TAU.shape == (6,)
        if one:
            TAU = TAU.reshape(1, 6)
        elif TAU.ndim != 2 or TAU.shape[1] != 6:
            raise ValueError(f"tau must have shape (6,) or (N, 6), got {TAU.shape}")
        N, nt = TAU.shape[0], self.n
        LO, HI = (self._LO, self._HI) if self._bounds_for == N else self._bounds(N)
        V, F, THR = np.empty((3, N, nt))          # C-contiguous rows: the same kernel type as separate arrays
        ACH, SAT, ITS = np.empty((N, 6)), np.empty((N, nt), dtype=np.bool_), np.empty(N, dtype=np.int64)
        if not _allocate_kernel(TAU, self._TP, self._span, self.T, self._A, self._srow, self._rows, self._nrows,
                                self._order, self._faces, LO, HI, self._is_bounded, self.f_max, self.coeffs, self._thr,
                                V, F, THR, ACH, SAT, ITS):
            raise ValueError("tau holds a non-finite value (NaN/inf): refusing to allocate it")
        self.iterations = ITS   # active-set iterations per member (0: T^+ tau in the box)
        unmet = TAU - ACH
        if one:
            return Allocation(V[0], F[0], THR[0], ACH[0], SAT[0], unmet[0])
        return Allocation(V, F, THR, ACH, SAT, unmet)

    __call__ = allocate

    def wrench_error(self, tau, tau_achieved) -> np.ndarray:
        """Weighted wrench error ||W^(1/2)(tau_achieved - tau)|| per member (the norm the QP minimises)."""
        e = np.asarray(tau_achieved, dtype=float) - np.asarray(tau, dtype=float)
        return np.sqrt((e * e * self.weights).sum(axis=-1))
