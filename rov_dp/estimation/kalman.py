"""Discrete Kalman filter on the linear model (A_L, B_L) (the paper's Eqs. 9-12), batch-first, measurements fused
at their acquisition time (rewind and replay over a short history), disturbance-force states, innovation gating.

The public filter, `KalmanFilter`; its parts:
  rov_dp.estimation.model              the model with the disturbance states, discretised exactly (Van Loan)
  rov_dp.estimation.components         the decoupled groups of states the filter computes (its cost)
  rov_dp.estimation.component_kernels  predict / update of one component (numba)
  rov_dp.estimation.history            the slots of the last `max_delay` seconds, where deliveries are placed
  rov_dp.estimation.replay             rewind and replay, one replay per read
  rov_dp.estimation.gate               the NIS gate
  rov_dp.estimation.sensor_table       validated sensors, descriptors, the gate's counters
  rov_dp.estimation.consistency        nees, anees_band

Prediction:  x <- Ad x + Bd tau (+ the rotation below);  P <- Ad P Ad^T + Qd.
Kinematics (`kinematics='rotation'`, default): A_L's eta1_dot = nu1 holds at rest only; the mean also moves the
position by (R(Theta) - I) nu1 dt over each interval (Fossen 2021, Eq. 2.18), Theta the attitude predicted for the
interval's end, nu1 the velocity at its start: a known input, so P (A_L's) stays shared by a batch.
Damping (`damping`, the vehicle's coefficients; config/kalman.yaml ships it on): the mean also gets the quadratic
drag on the velocity relative to the water, each DOF's current taken from its disturbance force (a known wrench,
rov_dp.estimation.component_kernels): the model at rest has no drag slope in sway (the BlueROV2's Y_v = 0), so
without it the velocity predicted between late position fixes ran away when the DVL dropped out.
Update with measurements z = H x + v, H = rows `indices` of I_12, v ~ N(0, R), Joseph form. Measurements taken at
the same time are fused as ONE update with their rows stacked and a block-diagonal R (equal to fusing them one
after the other when their noises are independent).

Delayed measurements (`fuse`). Every measurement carries its acquisition time t (rov_sim.sensors.Measurement.t =
delivery time - delay). It is added to the history's slot of its acquisition time and the filter replays from
there to the newest slot, so the estimate is exactly the one of a filter that had every measurement at the time
it was taken, and it is always for the newest time (the delivery time: the estimate the controller uses). `fuse`
only stages a delivery; the staged ones are placed and replayed in ONE numba kernel call when the estimate is
read (x, P, t), i.e. once per control step in the offline loop and in the node. A measurement older than the
history (at the last read) is dropped and counted (`late`). Measured cost (CPU time, alternating with the
pre-issue filter in one process, 2-core machine under load): 1.15x its cost per control step at batch 1, 2.0x at
batch 50.

Batch: x is (N, 12), P is (12, 12), ONE covariance shared by the batch. The Riccati recursion does not depend on
the measured values, only on the schedule (which sensors, when, with which R), so sharing P is exact as long as
every member sees the same measurement schedule - true for the tuner's population (one sensor suite per batch) -
and costs one recursion per step instead of N. The gate is the one place the schedule could differ per member; so
that a member's estimate never depends on the other members of its batch (a batch equals its members run one by
one, bit for bit), P takes every delivered measurement whatever the gate decided, and a member that rejected one
keeps its prior state there (its innovation is zeroed): after a rejection P is that of a filter that got the
measurement (optimistic by one sample's information; a streak of rejections ends after gate_streak).
Limitation: the covariance keeps A_L's kinematics (J = I), right for station keeping near heading 0; at large
headings its velocity-position coupling is approximate (the mean is rotated).

`predict` and `update` act on the current estimate directly (no history, no gate): the building blocks, and what
a caller without time stamps uses. Calling one of them restarts `fuse`'s history at the current estimate.
"""
from __future__ import annotations

import math

import numpy as np

from rov_dp.estimation import history as hist
from rov_dp.estimation.component_kernels import predict_kernel, update_kernel
from rov_dp.estimation.components import Components
from rov_dp.estimation.consistency import anees_band, nees
from rov_dp.estimation.gate import chi2_table
from rov_dp.estimation.model import NOISE_MODELS, PAPER_Q, AugmentedModel, as_cov, disturbance_params, van_loan
from rov_dp.estimation.replay import fuse_kernel
from rov_dp.estimation.sensor_table import SensorTable
from rov_sim.numba_arrays import kernel_array

__all__ = ["KalmanFilter", "PAPER_Q", "van_loan", "nees", "anees_band"]

KINEMATICS = ("rotation", "linear")   # eta1_dot = R(Theta) nu1 in the mean propagation, or A_L's identity
DAMPING = ("quadratic", "none")       # the vehicle's quadratic drag in the mean propagation, or A_L's alone
_NS = 1_000_000_000
_MAX_STAGED = 64       # fuse calls staged before they are fused even if the estimate is not read


def _to_ns(t) -> int:
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f"KalmanFilter.fuse: times must be finite, got {t!r}")
    return int(round(t * _NS))


def _damping_of(choice, vehicle):
    if choice == "none":
        return None
    if vehicle is None:
        from rov_sim.vehicle_params import load_vehicle
        vehicle = load_vehicle()
    return vehicle.linear_damping, vehicle.quadratic_damping


def _check_options(max_delay, gate_probability, gate_streak, kinematics):
    if not (math.isfinite(max_delay) and max_delay >= 0):
        raise ValueError(f"KalmanFilter: max_delay must be a finite number of seconds >= 0, got {max_delay!r}")
    if not 0.0 < gate_probability <= 1.0:
        raise ValueError(f"KalmanFilter: gate_probability must be in (0, 1] (1 = no gate), got {gate_probability!r}")
    if isinstance(gate_streak, bool) or not isinstance(gate_streak, (int, np.integer)) or gate_streak < 1:
        raise ValueError(f"KalmanFilter: gate_streak must be an integer >= 1 (rejections in a row), "
                         f"got {gate_streak!r}")
    if kinematics not in KINEMATICS:
        raise ValueError(f"KalmanFilter: kinematics must be one of {KINEMATICS}, got {kinematics!r}")


class KalmanFilter:
    """12-state KF on (A_L, B_L); x (N, 12) per member, P (12, 12) shared; see the module docstring.

    max_delay [s]: how far back `fuse` can place a measurement (its history); gate_probability: the NIS gate's
    chi-square quantile (1 = no gate); gate_streak: after that many rejections of a sensor in a row, its
    measurements are accepted again until one passes the gate; damping: None, or the vehicle's (linear (6,),
    quadratic (6,)) damping coefficients [N s/m, N s^2/m^2; N m s, N m s^2] for the mean propagation."""

    def __init__(self, A_L, B_L, Ts: float = 0.1, Q=PAPER_Q, x0=None, P0=None, batch: int = 1,
                 noise_model: str = "continuous", max_delay: float = 1.5, gate_probability: float = 0.999,
                 gate_streak: int = 2, disturbance=(), disturbance_noise=(), disturbance_variance=(),
                 kinematics: str = "rotation", damping=None):
        model = AugmentedModel(A_L, B_L, Ts, Q, P0, noise_model, disturbance, disturbance_noise,
                               disturbance_variance, damping)
        _check_options(max_delay, gate_probability, gate_streak, kinematics)
        self.model = model
        self.kinematics = kinematics
        self._rotate = kinematics == "rotation"
        self.A, self.B, self.Ts, self.noise_model = model.A_L, model.B_L, model.Ts, noise_model
        self.disturbance_dofs = model.disturbance_dofs
        self.n = n = model.n
        self.Q = model.Q12
        self._x0 = None if x0 is None else np.asarray(x0, dtype=float)
        self.max_delay, self.gate_probability, self.gate_streak = float(max_delay), float(gate_probability), \
            int(gate_streak)
        self._horizon_ns = _to_ns(self.max_delay)
        self._chi2 = chi2_table(gate_probability, n)
        self._damped, self._damp = model.damping_tables()
        self._comp = Components(n)
        self._hist = None
        for pattern in (model.A != 0, model.Q != 0, model.P0 != 0, model.damping_coupling()):
            self._couple(pattern)
        self._cache = {}
        self._sensors = SensorTable(n, self._couple)
        self._intervals = hist.IntervalTable(n, self._discrete)
        self.reset(batch)

    @classmethod
    def from_params(cls, params: dict, A_L, B_L, batch: int = 1, src: str = "parameters", vehicle=None):
        """From config/kalman.yaml's flat parameters: process_noise (12), process_noise_scale, noise_model,
        initial_covariance (12), prediction_period, max_delay, gate_probability, gate_streak, disturbance (DOF
        names), disturbance_noise, disturbance_variance (one per disturbance DOF), kinematics, damping
        ("quadratic": the coefficients of `vehicle`, the VehicleParams A_L and B_L come from, default
        rov_sim.vehicle_params.load_vehicle(); "none")."""
        from rov_dp.parameters import flatten, get_choice, get_float, get_int, get_vector
        if any(isinstance(v, dict) for v in params.values()):
            params = flatten(params)
        q = get_vector(params, "process_noise", 12, nonneg=True, src=src)
        q = q * get_float(params, "process_noise_scale", 1.0, positive=True, src=src)
        return cls(A_L, B_L, Ts=get_float(params, "prediction_period", 0.1, positive=True, src=src), Q=q,
                   P0=get_vector(params, "initial_covariance", 12, positive=True, src=src), batch=batch,
                   noise_model=get_choice(params, "noise_model", NOISE_MODELS, "continuous", src=src),
                   max_delay=get_float(params, "max_delay", 1.5, lo=0.0, src=src),
                   gate_probability=get_float(params, "gate_probability", 0.999, positive=True, hi=1.0, src=src),
                   gate_streak=get_int(params, "gate_streak", 2, lo=1, src=src),
                   kinematics=get_choice(params, "kinematics", KINEMATICS, "rotation", src=src),
                   damping=_damping_of(get_choice(params, "damping", DAMPING, "none", src=src), vehicle),
                   **disturbance_params(params, src))

    def _couple(self, pattern):
        """Merge the components `pattern` couples (rov_dp.estimation.components); the stored covariance entries
        between the merged ones are exactly zero and are zeroed."""
        joined = self._comp.couple(pattern)
        if joined is None:
            return
        if self._hist is not None:
            self._hist.zero_between(joined)
        if hasattr(self, "_Pa"):
            self._Pa[joined] = 0.0

    @property
    def components(self) -> list[tuple[int, ...]]:
        """The decoupled groups of states the filter works on (rov_dp.estimation.components)."""
        return self._comp.groups()

    def reset(self, batch: int | None = None, x0=None, P0=None):
        """Restart at x0 ((12,) or (N, 12), default the constructor's x0 or zeros) with covariance P0; forget the
        history and the gate's counts."""
        if batch is not None:
            if int(batch) < 1:
                raise ValueError(f"KalmanFilter.reset: batch must be >= 1, got {batch!r}")
            self.batch = int(batch)
        x0 = self._x0 if x0 is None else np.asarray(x0, dtype=float)
        xa = np.zeros((self.batch, self.n))           # the disturbance estimate starts at 0
        if x0 is not None:
            if x0.shape not in ((12,), (self.batch, 12)):
                raise ValueError(f"KalmanFilter.reset: x0 must have shape (12,) or ({self.batch}, 12), got {x0.shape}")
            xa[:, :12] = x0
        Pa = self.model.P0.copy()
        if P0 is not None:
            Pa[:12, :12] = as_cov(P0, 12, "P0 (initial covariance)")
        self._set(xa, Pa)
        self._couple(self._Pa != 0)
        self.innovation, self._Sinv, self._nis = np.zeros((self.batch, 0)), np.zeros((0, 0)), np.zeros(self.batch)
        self._t = self._t_ns = None   # time of the estimate for `fuse` [s, ns]; its first call sets it
        if self._hist is None or self._hist.N != self.batch:
            self._hist = hist.History(self.batch, self.n)
            # the staged fuse calls: per delivery (time [ns], end of its measurements) and its wrench; per
            # measurement (descriptor, acquisition time [ns], first column of its z in _zst)
            self._dl = np.zeros((_MAX_STAGED, 2), dtype=np.int64)
            self._dtau = np.zeros((_MAX_STAGED, self.batch, 6))
            self._st = np.zeros((6 * _MAX_STAGED, 3), dtype=np.int64)
            self._zst = np.zeros((self.batch, 12 * _MAX_STAGED))
        self._hist.clear()
        self._nd = self._nm = self._ncol = 0
        self._now_ns, self._now_t = -hist.NONE, None
        self._sensors.reset_counts(self.batch)

    def discretize(self, dt: float):
        """(Ad, Bd, Qd) for a prediction over dt, cached per dt (with the disturbance states, if any)."""
        return self._discrete(dt)[:3]

    def _discrete(self, dt: float):
        """(Ad, Bd, Qd, Bd^T) for dt, cached per dt; components that the discretised matrices couple (numerical
        fill-in) are merged."""
        key = round(float(dt), 12)
        hit = self._cache.get(key)
        if hit is None:
            hit = self.model.discretize(dt)
            self._couple((hit[0] != 0) | (hit[2] != 0))
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = hit
        return hit

    def predict(self, tau, dt: float | None = None) -> np.ndarray:
        """Propagate over dt (default Ts) with the wrench tau (N, 6) or (6,) held; returns x (N, 12).
        Acts on the current estimate (restarts `fuse`'s history there)."""
        dt = self.Ts if dt is None else float(dt)
        if not (dt >= 0.0 and dt < np.inf):
            raise ValueError(f"KalmanFilter.predict: dt must be >= 0, got {dt!r}")
        if self._nd:
            self._flush()
        if dt == 0.0:
            return self._x
        tau = self._tau(tau, "predict")
        Ad, _, Qd, BdT = self._discrete(dt)
        x = np.empty((self.batch, self.n))   # new arrays: callers may hold the previous x and P
        P = np.zeros((self.n, self.n))
        predict_kernel(self._comp.comp_n, self._comp.comp_idx, self._xa, tau, Ad, BdT, Qd, self._Pa, x, P,
                       self._rotate, dt, self._damped, self._damp)
        self._set(x, P)
        self._hist.clear()
        return self._x

    def _tau(self, tau, where):
        tau = kernel_array(tau)
        if tau.shape == (6,):
            return tau.reshape(1, 6)
        if tau.shape != (self.batch, 6):
            raise ValueError(f"KalmanFilter.{where}: tau must have shape (6,) or ({self.batch}, 6), got {tau.shape}")
        return tau

    def update(self, z, indices, R) -> np.ndarray:
        """Fuse one sensor now, ungated: z (N, k), or (k,) / (1, k) common to the batch, measures states `indices`
        (k distinct ints) with covariance R ((k, k) or (k,) variances). Returns x (N, 12); `.innovation` (N, k)
        holds each member's innovation (angles wrapped) and `.nis` its normalised square. Acts on the current
        estimate (restarts `fuse`'s history there)."""
        if self._nd:
            self._flush()
        idx, ang, R = self._sensors.measurement(indices, R)
        k = idx.size
        z = self._z(z, k, idx)
        x = np.empty((self.batch, self.n))   # new arrays: callers may hold the previous x and P
        P = np.empty((self.n, self.n))
        innov, Sinv = np.empty((self.batch, k)), np.empty((k, k))
        c = self._comp
        update_kernel(c.comp_n, c.comp_idx, c.state_comp, c.state_local, self._xa, self._Pa, idx, ang, R, z, x, P,
                      innov, Sinv)
        self._set(x, P)
        self.innovation, self._Sinv, self._nis = innov, Sinv, None
        self._hist.clear()
        return self._x

    def _z(self, z, k, idx):
        z = kernel_array(z)
        if z.shape == (k,):
            return z.reshape(1, k)
        if z.shape != (self.batch, k) and z.shape != (1, k):
            raise ValueError(f"KalmanFilter: z must have shape ({k},), (1, {k}) or ({self.batch}, {k}) for "
                             f"indices {np.ravel(idx).tolist()}, got {z.shape}")
        return z

    @property
    def nis(self) -> np.ndarray:
        """Normalised innovation squared of the last `update`, per member: nu^T S^-1 nu (chi-square with k degrees
        of freedom for a consistent filter). Computed when asked, not in every update: the tuner never reads it."""
        if self._nis is None:
            self._nis = np.einsum("na,ab,nb->n", self.innovation, self._Sinv, self.innovation)
        return self._nis

    # --- the estimate (brought up to date with the staged `fuse` calls when read) -------------------------------
    @property
    def x(self) -> np.ndarray:
        """The estimate (N, 12) [eta; nu] at time `t`. A new array whenever it changes: callers may keep one."""
        if self._nd:
            self._flush()
        return self._x

    @property
    def P(self) -> np.ndarray:
        """The covariance (12, 12) of the estimate, shared by the batch."""
        if self._nd:
            self._flush()
        if self._P is None:          # made when asked: the loop reads x every step, P rarely
            self._P = np.ascontiguousarray(self._Pa[:12, :12])
        return self._P

    @property
    def disturbance(self) -> np.ndarray:
        """The estimated disturbance force (N, len(disturbance_dofs)) [N, N m], body frame."""
        if self._nd:
            self._flush()
        return self._xa[:, 12:].copy()

    @property
    def disturbance_covariance(self) -> np.ndarray:
        if self._nd:
            self._flush()
        return self._Pa[12:, 12:].copy()

    def _set(self, xa, Pa):
        """The full estimate (with the disturbance states) and its [eta; nu] part (contiguous copies)."""
        self._xa, self._Pa = xa, Pa
        if self.n == 12:
            self._x, self._P = xa, Pa
        else:
            self._x, self._P = np.ascontiguousarray(xa[:, :12]), None

    @property
    def t(self):
        """Time [s] of the estimate (None before the first `fuse`)."""
        if self._nd:
            self._flush()
        return self._t

    # --- fusion at acquisition time ---------------------------------------------------------------------------
    def fuse(self, t: float, meas, tau) -> None:
        """A delivery at time t [s]: the measurements `meas` (objects with .name, .t (acquisition time), .z,
        .indices, .R as rov_sim.sensors.Measurement) are fused at their acquisition times and the estimate is
        brought to the newest time (t, or a later acquisition time) with the wrench tau ((N, 6) or (6,)) held over
        the new interval. The first delivery starts the history at its time with the current estimate as the prior
        there (no prediction). The call only stages the delivery; the deliveries staged since the estimate was
        last read are fused together in one replay when it is read (x, P, t): the result is the same, but
        for the gate, which then decides with every measurement placed (rov_dp.estimation.gate)."""
        t_ns = _to_ns(t)
        nd, nm, col = self._nd, self._nm, self._ncol
        M = len(meas)
        if nd == self._dl.shape[0] or nm + M > self._st.shape[0]:
            self._flush()
            nd = nm = col = 0
            if M > self._st.shape[0]:
                self._st = np.zeros((2 * M, 3), dtype=np.int64)
        batch = self.batch
        shape = tau.shape if type(tau) is np.ndarray else np.shape(tau)   # copied into the stage: no conversion
        if shape != (batch, 6) and shape != (6,):
            raise ValueError(f"KalmanFilter.fuse: tau must have shape (6,) or ({batch}, 6), got {shape}")
        now = t_ns
        descriptor = self._sensors.descriptor
        rows, zs, full = [], [], True
        col0 = col
        for m in meas:               # the per-sample Python of every control step: kept lean (no helper calls)
            d, k = descriptor(m)
            m_t = float(m.t)
            if not math.isfinite(m_t):
                raise ValueError(f"KalmanFilter.fuse: times must be finite, got {m_t!r}")
            m_ns = int(round(m_t * _NS))
            if m_ns > now:
                now = m_ns
            z = m.z
            shape = z.shape if type(z) is np.ndarray else np.shape(z)
            if shape != (batch, k):
                if shape != (1, k) and shape != (k,):
                    raise ValueError(f"KalmanFilter.fuse: {m.name} z must have shape ({k},), (1, {k}) or "
                                     f"({batch}, {k}), got {shape}")
                full = False
            rows.append((d, m_ns, col))
            zs.append(z)
            col += k
        if rows:
            while col > self._zst.shape[1]:
                self._zst = np.concatenate([self._zst, np.zeros_like(self._zst)], axis=1)
            zst, st, M = self._zst, self._st, len(rows)
            if M == 1:
                zst[:, col0:col] = zs[0]
                row = st[nm]
                row[0], row[1], row[2] = rows[0]
            else:                    # one numpy call for all, not one per measurement
                if full:
                    np.concatenate(zs, axis=1, out=zst[:, col0:col])
                else:
                    for z, (_, _, c) in zip(zs, rows):
                        zst[:, c:c + z.shape[-1]] = z
                st[nm:nm + M] = rows
            nm += M
        self._dl[nd] = now, nm
        self._dtau[nd] = tau
        if now >= self._now_ns:
            self._now_ns, self._now_t = now, float(t) if now == t_ns else now / _NS
        self._nd, self._nm, self._ncol = nd + 1, nm, col

    def _flush(self):
        """Fuse the staged deliveries: place them (repeated when it asks for an interval or more room), then replay."""
        h, s, nd = self._hist, self._sensors, self._nd
        if h.empty:                         # the history starts at the estimate's time
            first = int(self._dl[0, 0])
            start = first if self._t is None else min(first, self._t_ns)
            h.start(start, self._xa, self._Pa)
        n = self.n
        x, P = np.empty((self.batch, n)), np.empty((n, n))   # new: callers may hold the old ones
        dl, dtau, st = self._dl[:nd], self._dtau[:nd], self._st[:self._nm]
        d = j = 0
        while True:
            tab = self._intervals
            code, d, j, need, changed = fuse_kernel(
                d, j, dl, dtau, st, self._zst, h.state, self._horizon_ns, self._xa, self._Pa, h.arrays(),
                self._comp.tables(), s.desc(), tab.tab, tab.tab_ns, self._chi2, self.gate_streak, s.counts(),
                s.late, self._rotate, self._damped, self._damp, x, P)
            if code == hist.PLACED:
                break
            if code == hist.NEED_INTERVAL:
                tab.row(int(need), h)
            else:
                h.grow(code)
        self._nd = self._nm = self._ncol = 0
        if changed:
            self._set(x, P)
        if self._t is None or self._now_ns > self._t_ns:
            self._t, self._t_ns = self._now_t, self._now_ns

    # --- the gate's counts --------------------------------------------------------------------------------------
    def _per_sensor(self, table):
        if self._nd:
            self._flush()
        return self._sensors.per_sensor(table)

    @property
    def rejected(self) -> dict:
        """{sensor name: (N,) number of its measurements the gate rejected, per member} since the last reset."""
        return self._per_sensor(self._sensors.rejected)

    @property
    def accepted(self) -> dict:
        """{sensor name: (N,) number of its measurements fused, per member} since the last reset."""
        return self._per_sensor(self._sensors.accepted)

    @property
    def last_nis(self) -> dict:
        """{sensor name: (N,) NIS of its latest gated measurement} (NaN before the first)."""
        return self._per_sensor(self._sensors.last_nis)

    @property
    def late(self) -> dict:
        """{sensor name: number of its measurements dropped because they were older than the history}."""
        return {name: int(v) for name, v in self._per_sensor(self._sensors.late).items()}
