"""PID baseline of the paper (Eq. 26, Table 2), per DOF on the filtered pose error, batch-first, ROS-free.

Continuous law per DOF j (parallel form, MATLAB's PID block; the paper's printed Eq. 26 is garbled by the PDF
extraction, docs/design.md §5 fixes it):

    C_j(s) = P + I / s + D N / (1 + N / s) = P + I / s + D N s / (s + N)      (N = 0: pure derivative D s)
    e = r_1 - eta_f  (yaw, roll and pitch errors wrapped to (-pi, pi]),   r_1 = At(s) r  (Eq. 6, attenuator.py)
    tau_NED = C(s) e  (a generalised force in the NED/Euler-angle coordinates of eta)
    tau     = J(eta_f)^T tau_NED = [R^T tau_NED[:3]; T^T tau_NED[3:]]   (Fossen 2021, Eq. 2.40 for J = diag(R, T))

The J^T map is the virtual-work dual of eta_dot = J nu: the body wrench doing the same work as tau_NED.

Discretisation at the control period Ts, Tustin (s -> (2/Ts)(z - 1)/(z + 1)), per DOF, e_k = e(t_k):
    p_k = P e_k
    i_k = i_{k-1} + I Ts/2 (e_k + e_{k-1})                                  trapezoidal integral
    d_k = a d_{k-1} + c (e_k - e_{k-1}),  a = (2 - N Ts)/(2 + N Ts),  c = 2 D N/(2 + N Ts)
    N = 0 (pure derivative): Tustin would put a pole at z = -1 (an undamped oscillation at the Nyquist rate), so
          the backward difference d_k = (D / Ts)(e_k - e_{k-1}) is used instead (a = 0, c = D / Ts).
    tau_NED,k = p_k + i_k + d_k
The first update after reset() sets e_{-1} = e_0, i = d = 0: the run starts from its initial condition without
a derivative kick or an integral of the time before it. The integral state holds I * integral (not the bare
integral), so a gain change at run time (set_gains) does not bump the output. Angle-error differences are
wrapped too, so an error crossing +-pi does not kick the derivative.

Anti-windup (`anti_windup`): conditional integration (clamping; Astrom & Hagglund 2006, Advanced PID Control,
section 3.5): while a DOF is saturated and the error would push it further, that DOF's integral is held.
"Saturated" is what the allocation reports when the loop feeds back the achieved wrench (update's
tau_applied, as closed_loop and the controller node do): the previous command's unmet wrench
tau - tau_achieved, mapped to the NED/Euler coordinates of the PID (J(eta)^-T), has the sign of the error.
Without that feedback it falls back to |tau_NED| > tau_limit per DOF. The paper's PID has none (`anti_windup:
false` keeps it, the faithful ablation); config/controller.yaml says which is the shipped default and why.

Diagnostics: `p`, `i`, `d` are the body-frame parts J^T p, J^T i, J^T d (they sum to tau), `r_1` the
attenuated reference.

Euler singularity: J(eta)^T has T(eta)^T with 1/cos(theta), so near theta = +-90 deg the moment map amplifies
without bound (it is clamped at |cos theta| >= GIMBAL_COS_TOL to stay finite). The plant has no such singularity
(it integrates a quaternion), the controller's law does: `singular` (N,) is True for a member whose estimated
pitch was beyond SINGULAR_PITCH_DEG at the last update (amplification 1/cos > 11.5), which the closed loop
reports (its `singular` output; `ok` is false for that member) and the node logs — reported, not hidden.

Stability (docs/design.md §5 "Measured facts"): `pole_radius` computes, per DOF, max |z| of the linear
sampled loop: the vehicle's linear model at rest (linear.linearize: rigid body + added mass, linear damping,
restoring stiffness; decoupled per DOF at rest), driven through the thruster dynamics K(s) of von Benzon Eq. 19
(lqr.augment_thrusters), ZOH at Ts, with this Tustin controller in the loop (the same coefficients as update()).
Table 2's gains give at Ts = 0.1 s: x 1.18, y 1.12, z 1.03, roll 2.69, pitch 2.22, yaw 0.97 (unstable except
yaw); roll needs Ts <= 0.005 s (it is 1.006 at 0.01 s). The x and y loops are unstable at every period and in
continuous time (`continuous_max_real` > 0): PI on a mass with little or no linear damping behind the thruster
lag; only quadratic drag and saturation bound them (a limit cycle). See config/controller.yaml (pid block).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rov_sim.gnc import GIMBAL_COS_TOL, ssa_scalar
from rov_sim.numba_arrays import kernel_array

from rov_dp.control.attenuator import PAPER_TIME_CONSTANTS, Attenuator, shaping_from_params, time_constants_from_params
from rov_dp.parameters import as_gain, checked_batch

__all__ = ["PIDController", "TABLE2", "pid_coefficients", "pole_radius", "continuous_max_real",
           "stability_report", "max_stable_period", "body_wrench"]

# The paper's Table 2, DOF order x, y, z, phi, theta, psi (also in config/controller.yaml, pid block).
TABLE2 = {
    "P": (1356.97, 764.73, 609.1827, 391.93, 81.43, 4.4466),
    "I": (80.49, 1.31, 152.28, 293.52, 76.20, 0.6539),
    "D": (0.0, 0.0, 2.08, 12.64, 20.38, 7.41),
    "N": (0.0, 100.0, 2.08, 100.0, 136.40, 17.66),
}
_ANG = slice(3, 6)
_UNMET_TOL = 1e-6   # N, N m: an unmet wrench below this is round-off of the allocation, not saturation
GAIN_NAMES = ("P", "I", "D", "N")
_NO_LIMIT = np.full(6, np.inf)
SINGULAR_PITCH_DEG = 85.0      # beyond it the Euler-rate map of J^T amplifies moments by more than 1/cos 85 = 11.5
_SINGULAR_COS = float(np.cos(np.radians(SINGULAR_PITCH_DEG)))


def pid_coefficients(I, D, N, Ts):
    """(h, a, c) of the discrete PID per DOF: integral step h = I Ts / 2, derivative d_k = a d_{k-1} + c de_k."""
    I, D, N = (np.asarray(v, dtype=float) for v in (I, D, N))
    pure = N == 0.0
    Nn = np.where(pure, 1.0, N)
    a = np.where(pure, 0.0, (2.0 - Nn * Ts) / (2.0 + Nn * Ts))
    c = np.where(pure, D / Ts, 2.0 * D * Nn / (2.0 + Nn * Ts))
    return I * Ts / 2.0, a, c


@njit(cache=True)
def _body_wrench(eta, t_ned, out):
    """out[k, n] = J(eta[n])^T t_ned[k, n] for a stack k of NED wrenches: [R^T f; T^T m] with Fossen's Rzyx
    (Eq. 2.18) and Tzyx (Eq. 2.41); |cos theta| is kept >= GIMBAL_COS_TOL so the output stays finite."""
    for n in range(eta.shape[0]):
        phi, th, psi = eta[n, 3], eta[n, 4], eta[n, 5]
        cphi, sphi = np.cos(phi), np.sin(phi)
        cth, sth = np.cos(th), np.sin(th)
        cpsi, spsi = np.cos(psi), np.sin(psi)
        if abs(cth) < GIMBAL_COS_TOL:   # pitch at +-90 deg: T(eta) is singular
            cth = GIMBAL_COS_TOL if cth >= 0 else -GIMBAL_COS_TOL
        r00, r01, r02 = cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth
        r10, r11, r12 = spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi
        r20, r21, r22 = -sth, cth * sphi, cth * cphi
        t01, t02 = sphi * sth / cth, cphi * sth / cth        # T = [[1, t01, t02], [0, c, -s], [0, t21, t22]]
        t21, t22 = sphi / cth, cphi / cth
        for k in range(t_ned.shape[0]):
            f0, f1, f2 = t_ned[k, n, 0], t_ned[k, n, 1], t_ned[k, n, 2]
            m0, m1, m2 = t_ned[k, n, 3], t_ned[k, n, 4], t_ned[k, n, 5]
            out[k, n, 0] = r00 * f0 + r10 * f1 + r20 * f2
            out[k, n, 1] = r01 * f0 + r11 * f1 + r21 * f2
            out[k, n, 2] = r02 * f0 + r12 * f1 + r22 * f2
            out[k, n, 3] = m0
            out[k, n, 4] = t01 * m0 + cphi * m1 + t21 * m2
            out[k, n, 5] = t02 * m0 - sphi * m1 + t22 * m2


def body_wrench(eta, tau_ned) -> np.ndarray:
    """tau_body = J(eta)^T tau_NED for eta (N, 6) and tau_ned (N, 6) or a stack (k, N, 6)."""
    eta = np.ascontiguousarray(eta, dtype=float)
    t = np.asarray(tau_ned, dtype=float)
    stack = np.ascontiguousarray(t if t.ndim == 3 else t[None])
    out = np.empty_like(stack)
    _body_wrench(eta, stack, out)
    return out if t.ndim == 3 else out[0]


@njit(cache=True)
def _ned_from_body(eta, tau_body, out):
    """out[n] = J(eta[n])^-T tau_body[n]: the NED/Euler generalised force doing the work of a body wrench,
    [R f; T^-T m] with T^-1 = [[1, 0, -s th], [0, c phi, s phi c th], [0, -s phi, c phi c th]] (Fossen Eq. 2.41)."""
    for n in range(eta.shape[0]):
        phi, th, psi = eta[n, 3], eta[n, 4], eta[n, 5]
        cphi, sphi = np.cos(phi), np.sin(phi)
        cth, sth = np.cos(th), np.sin(th)
        cpsi, spsi = np.cos(psi), np.sin(psi)
        f0, f1, f2 = tau_body[n, 0], tau_body[n, 1], tau_body[n, 2]
        m0, m1, m2 = tau_body[n, 3], tau_body[n, 4], tau_body[n, 5]
        out[n, 0] = cpsi * cth * f0 + (-spsi * cphi + cpsi * sth * sphi) * f1 + (spsi * sphi + cpsi * cphi * sth) * f2
        out[n, 1] = spsi * cth * f0 + (cpsi * cphi + sphi * sth * spsi) * f1 + (-cpsi * sphi + sth * spsi * cphi) * f2
        out[n, 2] = -sth * f0 + cth * sphi * f1 + cth * cphi * f2
        out[n, 3] = m0
        out[n, 4] = cphi * m1 - sphi * m2
        out[n, 5] = -sth * m0 + sphi * cth * m1 + cphi * cth * m2


@njit(cache=True)
def _pid_step(eta, r1, P, h, a, c, lim, anti_windup, use_unmet, tau_prev, applied, first, integ, deriv, eprev,
              parts, tau, singular):
    """One update() for the batch, in place on the states integ, deriv, eprev (N, 6); gains (1|N, 6).
    Writes the NED parts, then maps them (and their sum) to the body frame with J(eta)^T. With use_unmet the
    previous command tau_prev's shortfall against the achieved `applied` (N, 6), in NED coordinates, decides the
    anti-windup hold. singular (N,): |cos(theta)| below the controller's singularity threshold. (One kernel
    call per update: the control step's Python overhead is a budget, issue 17.)"""
    N = eta.shape[0]
    per = P.shape[0] > 1
    unmet = np.empty((N, 6))
    if use_unmet:
        shortfall = np.empty((N, 6))
        for n in range(N):
            for j in range(6):
                shortfall[n, j] = tau_prev[n, j] - applied[n, j]
        _ned_from_body(eta, shortfall, unmet)
    for n in range(N):
        singular[n] = abs(np.cos(eta[n, 4])) < _SINGULAR_COS
    for n in range(N):
        g = n if per else 0
        for j in range(6):
            e = r1[n, j] - eta[n, j]
            if j >= 3:
                e = ssa_scalar(e)
            p = P[g, j] * e
            if first:                        # the run starts here: no integral of the time before, no kick
                i, d = integ[n, j], deriv[n, j]
            else:
                de = e - eprev[n, j]
                if j >= 3:
                    de = ssa_scalar(de)
                i = integ[n, j] + h[g, j] * (e + eprev[n, j])
                d = a[g, j] * deriv[n, j] + c[g, j] * de
            if anti_windup:
                if use_unmet:
                    hold = unmet[n, j] * e > 0.0 and abs(unmet[n, j]) > _UNMET_TOL
                else:
                    u = p + i + d
                    hold = abs(u) > lim[j] and u * e > 0.0
                if hold:
                    i = integ[n, j]          # conditional integration: hold while saturated and pushing on
            integ[n, j], deriv[n, j], eprev[n, j] = i, d, e
            parts[0, n, j], parts[1, n, j], parts[2, n, j] = p, i, d
    _body_wrench(eta, parts, parts)        # in place: each row is read before it is written
    for n in range(N):
        for j in range(6):
            tau[n, j] = parts[0, n, j] + parts[1, n, j] + parts[2, n, j]


def _as_gain(value, name, batch, nonneg=True):
    return as_gain(value, "PID gain " + name, batch, nonneg)


class PIDController:
    """Six parallel PIDs (Eq. 26) on the filtered pose error, output mapped to the body frame with J(eta)^T.

    Gains (6,) or (N, 6) per member (the GA); Ts the control period; attenuator time constants of Eq. (6)
    (zeros = no attenuation); anti_windup with tau_limit (6,) [N, N m] on the NED output per DOF.
    Interface shared with L1Controller: reset(batch), tau = update(x_f, r), diagnostics, r_1.
    """

    def __init__(self, P=TABLE2["P"], I=TABLE2["I"], D=TABLE2["D"], N=TABLE2["N"], Ts: float = 0.1,
                 attenuator_time_constants=PAPER_TIME_CONSTANTS, anti_windup: bool = False, tau_limit=None,
                 batch: int = 1, reference_shaping=None):
        if not (np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"PIDController: control period Ts must be > 0, got {Ts!r}")
        self.Ts = float(Ts)
        self.batch = int(batch)
        if self.batch < 1:
            raise ValueError(f"PIDController: batch must be >= 1, got {batch!r}")
        self.anti_windup = bool(anti_windup)
        if self.anti_windup:
            if tau_limit is None:
                raise ValueError("PIDController: anti_windup needs tau_limit (6 positive numbers, N and N m)")
            lim = np.asarray(tau_limit, dtype=float)
            if lim.shape != (6,) or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
                raise ValueError(f"PIDController: tau_limit must be 6 positive numbers, got {tau_limit!r}")
            self.tau_limit = lim
        else:
            self.tau_limit = None if tau_limit is None else np.asarray(tau_limit, dtype=float)
        self.attenuator = Attenuator(self.Ts, attenuator_time_constants, self.batch, **(reference_shaping or {}))
        self.P = self.I = self.D = self.N = None
        self.set_gains(P, I, D, N)
        self.reset(self.batch)

    # ---- construction from parameters --------------------------------------------------------------------------
    @classmethod
    def from_params(cls, params: dict, batch: int = 1, src: str = "parameters"):
        """Build from the flat parameters of config/controller.yaml: `pid.p`, `pid.i`, `pid.d`, `pid.n`,
        `pid.control_period` (else `control_period`), `pid.anti_windup`, `pid.tau_limit`,
        `attenuator.*` (time constants, reference shaping)."""
        from rov_dp.parameters import flatten, get_bool, get_float, get_vector
        if any(isinstance(v, dict) for v in params.values()):
            params = flatten(params)
        Ts = get_float(params, "pid.control_period", params.get("control_period"), positive=True, src=src)
        aw = get_bool(params, "pid.anti_windup", False, src=src)
        lim = get_vector(params, "pid.tau_limit", 6, positive=True, src=src) if "pid.tau_limit" in params else None
        return cls(P=get_vector(params, "pid.p", 6, nonneg=True, src=src),
                   I=get_vector(params, "pid.i", 6, nonneg=True, src=src),
                   D=get_vector(params, "pid.d", 6, nonneg=True, src=src),
                   N=get_vector(params, "pid.n", 6, nonneg=True, src=src),
                   Ts=Ts, anti_windup=aw, tau_limit=lim,
                   attenuator_time_constants=time_constants_from_params(params, src),
                   reference_shaping=shaping_from_params(params, src),
                   batch=batch)

    # ---- state and gains -----------------------------------------------------------------------------------------
    def reset(self, batch: int | None = None, r0=None):
        """Fresh episode for `batch` vehicles: integrals and derivative filters at 0, attenuator at r0."""
        if batch is not None:
            self.batch = checked_batch("PIDController.reset", batch, {n: getattr(self, n) for n in GAIN_NAMES})
        N = self.batch
        self.attenuator.reset(N, r0)
        self.r_1 = self.attenuator.r_1
        self.integral = np.zeros((N, 6))
        self.deriv = np.zeros((N, 6))
        self.e_prev = np.zeros((N, 6))
        self._started = False
        self._tau = np.zeros((N, 6))       # the last commanded wrench (anti-windup on the allocation's shortfall)
        self.singular = np.zeros(N, dtype=bool)
        z = np.zeros((N, 6))
        self.diagnostics = {"p": z, "i": z.copy(), "d": z.copy(), "r_1": z.copy()}

    def set_gains(self, P=None, I=None, D=None, N=None):
        """Change any of the gains at run time ((6,) or (batch, 6), all >= 0); the integral is kept."""
        new = {}
        for name, val in zip(GAIN_NAMES, (P, I, D, N)):
            new[name] = getattr(self, name) if val is None else _as_gain(val, name, self.batch)
        rows = max(v.shape[0] for v in new.values())          # one row shared, or one per member
        for name in GAIN_NAMES:
            new[name] = np.ascontiguousarray(np.broadcast_to(new[name], (rows, 6)))
        self.P, self.I, self.D, self.N = new["P"], new["I"], new["D"], new["N"]
        h, a, c = pid_coefficients(self.I, self.D, self.N, self.Ts)
        self._h, self._a, self._c = (np.ascontiguousarray(v) for v in (h, a, c))

    @property
    def gains(self) -> dict:
        return {"P": self.P, "I": self.I, "D": self.D, "N": self.N}

    # ---- the control law -----------------------------------------------------------------------------------------
    def update(self, x_f, r, tau_applied=None) -> np.ndarray:
        """Body wrench tau (N, 6) from the filtered state x_f (N, 12) and the raw set-point r (N, 6) or (6,).

        tau_applied (N, 6): the wrench the allocation achieved for the previous tau; with anti_windup its
        shortfall decides which integrals are held (module docstring)."""
        x_f = np.asarray(x_f, dtype=float)
        if x_f.shape != (self.batch, 12):
            raise ValueError(f"PIDController.update: x_f must have shape ({self.batch}, 12), got {x_f.shape}")
        use_unmet = self.anti_windup and tau_applied is not None and self._started
        applied = self._tau
        if use_unmet:
            applied = kernel_array(tau_applied)
            if applied.shape != (self.batch, 6):
                raise ValueError(f"PIDController.update: tau_applied must have shape ({self.batch}, 6), "
                                 f"got {applied.shape}")
        r1 = self.attenuator.update(r)
        if not self._started:
            self._started = True
            first = True
        else:
            first = False
        parts = np.empty((3, self.batch, 6))
        tau = np.empty((self.batch, 6))
        singular = np.empty(self.batch, dtype=np.bool_)
        lim = self.tau_limit if self.anti_windup else _NO_LIMIT
        _pid_step(kernel_array(x_f[:, :6]), kernel_array(r1), self.P, self._h, self._a, self._c, lim,
                  self.anti_windup, use_unmet, self._tau, applied, first, self.integral, self.deriv, self.e_prev,
                  parts, tau, singular)
        self._tau = tau
        self.r_1 = r1
        self.singular = singular
        self.diagnostics = {"p": parts[0], "i": parts[1], "d": parts[2], "r_1": r1}
        return tau

    # ---- stability of the linear loops ---------------------------------------------------------------------------
    def stability(self, vehicle=None, thrusters: bool = True) -> dict:
        """stability_report for this controller's gains (first member if per-member) and period."""
        return stability_report(self.P[0], self.I[0], self.D[0], self.N[0], self.Ts, vehicle, thrusters)


# ---- linear per-DOF loop analysis ------------------------------------------------------------------------------
_PLANT_CACHE: dict = {}


def _dof_plants(vehicle=None, thrusters: bool = True):
    """Per DOF j the continuous (A, B, C) of eta_j driven by tau_j: the 2-state block [eta_j, nu_j] of the
    linear model at rest (decoupled there for the BlueROV2: M diagonal, r_g = 0), optionally behind K(s).
    Cached per vehicle parameter object (the analysis calls it many times)."""
    from rov_sim.vehicle_params import VehicleParams, load_vehicle
    from rov_dp.control.linear_model import linearize
    from rov_dp.control.lqr import augment_thrusters
    params = vehicle.params if hasattr(vehicle, "params") else vehicle
    key = (None if params is None else id(params), bool(thrusters))
    hit = _PLANT_CACHE.get(key)
    if hit is not None and (params is None or hit[0] is params):
        return hit[1]
    if params is None:
        params = load_vehicle()
    if not isinstance(params, VehicleParams):
        raise TypeError(f"need a rov_sim Vehicle or VehicleParams, got {type(vehicle).__name__}")
    A_L, B_L = linearize(params)
    out = []
    for j in range(6):
        idx = [j, 6 + j]
        A = A_L[np.ix_(idx, idx)]
        B = B_L[idx][:, [j]]
        if thrusters:
            A, B = augment_thrusters(A, B, params.thruster_num, params.thruster_den)
        C = np.zeros((1, A.shape[0]))
        C[0, 0] = 1.0
        out.append((A, B, C))
    _PLANT_CACHE[key] = (params, out)
    return out


def _controller_ss(P, I, D, N, Ts):
    """Discrete (Ac, Bc, Cc, Dc) of the update() recursion for one DOF (input e_k, output tau_k).

    States [i_{k-1}, d_{k-1}, e_{k-1}], dropping the integrator if I = 0 and the filter if D = 0 (they would be
    unobservable modes, the integrator's at z = 1)."""
    h, a, c = (float(v) for v in pid_coefficients(I, D, N, Ts))
    rows_A = [[1.0, 0.0, h], [0.0, a, -c], [0.0, 0.0, 0.0]]
    Bc = np.array([h, c, 1.0])
    Cc = np.array([1.0, a, h - c])
    Dc = P + h + c
    keep = [k for k, on in enumerate((I != 0.0, D != 0.0, I != 0.0 or D != 0.0)) if on]
    Ac = np.array(rows_A)[np.ix_(keep, keep)]
    return Ac, Bc[keep], Cc[keep], Dc


def _dof_radius(plant, P, I, D, N, Ts):
    from rov_dp.control.linear_model import zoh
    A, B, C = plant
    Ad, Bd = zoh(A, B, Ts)
    Ac, Bc, Cc, Dc = _controller_ss(P, I, D, N, Ts)
    n, m = Ad.shape[0], Ac.shape[0]
    # e = -y = -C x (r = 0); u = Cc xi + Dc e; x+ = Ad x + Bd u; xi+ = Ac xi + Bc e
    F = np.zeros((n + m, n + m))
    F[:n, :n] = Ad - Dc * (Bd @ C)
    F[:n, n:] = np.outer(Bd[:, 0], Cc)
    F[n:, :n] = -np.outer(Bc, C[0])
    F[n:, n:] = Ac
    return float(np.abs(np.linalg.eigvals(F)).max())


def pole_radius(P, I, D, N, Ts: float, vehicle=None, thrusters: bool = True) -> np.ndarray:
    """(6,) max |z| of each DOF's linear sampled loop (ZOH plant [+ thruster dynamics], Tustin PID at Ts)."""
    P, I, D, N = (np.broadcast_to(np.asarray(v, dtype=float), (6,)) for v in (P, I, D, N))
    if not (np.isfinite(Ts) and Ts > 0):
        raise ValueError(f"pole_radius: Ts must be > 0, got {Ts!r}")
    plants = _dof_plants(vehicle, thrusters)
    return np.array([_dof_radius(plants[j], P[j], I[j], D[j], N[j], Ts) for j in range(6)])


def continuous_max_real(P, I, D, N, vehicle=None, thrusters: bool = True) -> np.ndarray:
    """(6,) largest real part of each DOF's continuous closed-loop poles (> 0: unstable even in continuous time)."""
    P, I, D, N = (np.broadcast_to(np.asarray(v, dtype=float), (6,)) for v in (P, I, D, N))
    out = np.empty(6)
    for j, (A, B, C) in enumerate(_dof_plants(vehicle, thrusters)):
        n = A.shape[0]
        # controller states: integral xi_i' = e; filter xi_d' = -N xi_d + e, output D N (e - N xi_d) (= D N s/(s+N))
        if N[j] > 0:
            Ac = np.array([[0.0, 0.0], [0.0, -N[j]]])
            Bc = np.array([1.0, 1.0])
            Cc = np.array([I[j], -D[j] * N[j] * N[j]])
            Dc = P[j] + D[j] * N[j]
            F = np.zeros((n + 2, n + 2))
            F[:n, :n] = A - Dc * (B @ C)
            F[:n, n:] = np.outer(B[:, 0], Cc)
            F[n:, :n] = -np.outer(Bc, C[0])
            F[n:, n:] = Ac
        else:
            # pure derivative: u = P e + I xi + D e_dot, e_dot = -C A x - C B u (C B = 0: relative degree >= 2)
            F = np.zeros((n + 1, n + 1))
            F[:n, :n] = A - B @ (P[j] * C + D[j] * (C @ A))
            F[:n, n] = B[:, 0] * I[j]
            F[n, :n] = -C[0]
        out[j] = np.linalg.eigvals(F).real.max()
    return out


def max_stable_period(P, I, D, N, vehicle=None, thrusters: bool = True, lo: float = 1e-4, hi: float = 0.2,
                      tol: float = 1e-5) -> np.ndarray:
    """(6,) per DOF the largest Ts in [lo, hi] with pole radius < 1 (bisection; assumes one crossing), NaN if
    unstable already at lo, hi if stable at hi."""
    P, I, D, N = (np.broadcast_to(np.asarray(v, dtype=float), (6,)) for v in (P, I, D, N))
    out = np.empty(6)
    plants = _dof_plants(vehicle, thrusters)
    for j in range(6):
        def rad(ts):
            return _dof_radius(plants[j], P[j], I[j], D[j], N[j], ts)
        if rad(lo) >= 1.0:
            out[j] = np.nan
            continue
        if rad(hi) < 1.0:
            out[j] = hi
            continue
        a, b = lo, hi
        while b - a > tol:
            m = 0.5 * (a + b)
            a, b = (m, b) if rad(m) < 1.0 else (a, m)
        out[j] = a
    return out


def stability_report(P, I, D, N, Ts: float, vehicle=None, thrusters: bool = True) -> dict:
    """Per DOF: pole radius at Ts, stable flag, largest continuous closed-loop real part (DOF order x..psi)."""
    rho = pole_radius(P, I, D, N, Ts, vehicle, thrusters)
    cre = continuous_max_real(P, I, D, N, vehicle, thrusters)
    return {"Ts": float(Ts), "thrusters": bool(thrusters), "pole_radius": rho, "stable": rho < 1.0,
            "continuous_max_real": cre}
