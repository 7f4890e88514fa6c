"""Modified L1-adaptive controller (the paper's Eqs. 13, 17-24, with the decisions of docs/design.md §5), batch-first.

Continuous design model and matrices (all computed, never typed):
    A_m = A_L - B_L K,  B_m = B_L,  omega0 = I_6                                      (Eqs. 17-18)
    A_m^T P_m + P_m A_m = -Q_m   (python-control `lyap(A_m^T, Q_m)` solves A X + X A^T + Q = 0)
    Q_m default diag(1 pose, 0.1 linear velocity, 0.01 angular velocity): for large Gamma the adaptation's
    slowest mode tends to the zero of B_m^T P_m (sI - A_m)^-1 B_m, per DOF at s = -q_eta k2 / (q_eta + q_nu k1)
    (k1, k2 the closed loop's stiffness and damping per unit mass); Q_m = I puts it at ~0.3 rad/s in roll.

Per control step k (period Ts), for every member of the batch:
    r_1     = At(s) r                         reference attenuator, Eq. (6) (attenuator.py)
    x~      = x^_a - x_f                      prediction error, Eq. (20) (angles wrapped with ssa)
    s^     <- s^ + Ts Gamma Proj(s^, -B_m^T P_m x~)                 adaptation, Eq. (21), forward Euler
    r_ffp   = Kg r_1                          feed-forward pre-filter, Eq. (24), Kg diagonal (6,) per member
              + K_nu r_1_dot                  with `velocity_feedforward`: the LQR's velocity gain K_nu = K[:, 6:]
                                              on the reference's own speed (the shaped attenuator's rate over the
                                              coming step; nu = eta_dot in the model at rest the LQR is designed
                                              on), i.e. -K (x - [r_1; r_1_dot]): the LQR stops braking the
                                              vehicle while it follows a moving reference. 0 at rest, so the
                                              steady state and Kg below are unchanged. Off: Eq. (24) as printed.
    u_a     = (I + omega0)^-1 (r_ffp - s^)    form `algebraic` (default): Eqs. 22-23 read literally
            = r_ffp - s^                      form `cancel`
            : u_a' = -k (omega0 u_a + s^ - r_ffp)   form `standard` (Cao-Hovakimyan C(s) = k/(s+k)),
              exact for inputs held over the step: u_a[k] = e^{-k Ts} u_a[k-1] + (1 - e^{-k Ts})(r_ffp - s^)
    tau     = -K x_f + u_a                    Eq. (13) with its sign slip corrected (docs/design.md §5)
    x^_a   <- Phi x^_a + G (omega0 u_a + s^)  state predictor, Eq. (19), exact ZOH at Ts:
              predictor `continuous` (default, docs/design.md §5): Phi = e^{A_m Ts}, G = int_0^Ts e^{A_m s} ds B_m
              predictor `sampled`: Phi = A_d - B_d K, G = B_d — the exact model of the sampled LQR loop
              (both have the same equilibria, so the same steady state and the same Kg).

Saturation feedback (anti-windup of the adaptation; `saturation_feedback`, default on): the plant receives the
wrench the allocation achieved, tau_ach = tau + (tau_ach - tau), not tau. The predictor above is driven by the
commanded u_a, so while the thrusters saturate x~ grows by the shortfall and s^ adapts to it as if it were a
disturbance: it winds up and keeps pushing after the saturation ends. With the achieved wrench of the previous
step (update's tau_applied) the predictor's last step is corrected by G (tau_ach - tau) (exact: the predictor
is linear in its input), i.e. it is driven by u_a + (tau_ach - tau) + s^, what the plant got; s^ then
estimates the disturbance only (the usual remedy for adaptive laws under actuator saturation: drive the
reference model / predictor with the input the plant actually receives; Lavretsky & Wise 2013, Robust and
Adaptive Control, Springer). Off (or no tau_applied) is the paper's predictor.

Projection (Hovakimyan & Cao, L1 Adaptive Control Theory, 2010, Def. B.3; Lavretsky & Wise), per DOF:
    f(s) = ((1 + eps) s^2 - s_max^2) / (eps s_max^2);  Proj(s, y) = y (1 - f)  if f > 0 and y s > 0, else y.
The identity inside |s| <= s_max / sqrt(1 + eps); zero outward push on |s| = s_max. The Euler step of the law
may overshoot the boundary by one step's worth, so s^ is also clipped to [-s_max, s_max] after each step: the
bound then holds exactly in discrete time.

Steady state (constant matched disturbance s, s^ -> s, eta = G0 (omega0 u_a + s), G0 = -C A_m^-1 B_m):
    algebraic: eta = G0 (Kg r + s) / 2  -> starting Kg = 2 G0^-1 and a residual G0 s / 2 from a disturbance;
    cancel, standard: eta = G0 Kg r     -> starting Kg = G0^-1, disturbance cancelled.
G0^-1 = K_eta + G_rest exactly (K_eta = K[:, :6], G_rest = restoring stiffness dg/deta), because nu = 0 at
rest; for the neutral BlueROV2 at rest A_L, B_L, K, P_m are decoupled per DOF, so G0^-1 is diagonal to
rounding (`starting_kg(..., full=True)` returns the matrix so the off-diagonal terms can be checked).

Stability limit on Gamma: without projection (inside the inner ball) the loop plant (ZOH, sampled LQR) +
predictor + adaptation + u_a law is a linear discrete system in (x, x^_a, s^, u_a); its spectral radius depends
on Gamma. `gamma_limits()` gives, per DOF, the Gamma_i where that radius first reaches 1 (the other DOFs not
adapting), `gamma_scale_limit(gamma)` the largest multiplier c with c*gamma stable; `set_gains` refuses a Gamma
whose loop radius is >= 1 with a ValueError that gives the limits. The refusal uses the nominal model the
controller is designed on; `thrusters=(num, den)` adds the thruster lag K_th(s) to the analysed plant (it
roughly halves the limits; the shipped Gamma is <= 12.5 % of those) for reports such as `rov-dp simulate`.

Cost: one update of the whole batch is one fused numba kernel (~10 us for N = 50 plus the Python call);
Kg and Gamma may differ per member ((N, 6)), so a GA population runs in one call.

Yaw: the pose in x_f and x^_a is taken on the angular branch nearest r_1 (psi -> r_1 + ssa(psi - r_1)), so the
implied error K_eta (x - r) is wrapped to (-pi, pi] and a yaw estimate wrapping at +-pi does not kick tau.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg import solve_continuous_lyapunov

from rov_sim.gnc import ssa_scalar
from rov_sim.numba_arrays import kernel_array

from rov_dp.control.attenuator import (PAPER_TIME_CONSTANTS, Attenuator, as_reference, attenuate_member,
                                       shaping_from_params, time_constants_from_params)
from rov_dp.control.linear_model import C_ETA, zoh
from rov_dp.parameters import as_gain, checked_batch
from rov_sim.small_matvec import ZERO6, ZERO12, axpy6, axpy12

__all__ = ["L1Controller", "FORMS", "DEFAULT_Q_M", "PREDICTORS", "projection", "lyapunov_P", "dc_gain", "starting_kg"]

FORMS = ("algebraic", "cancel", "standard")
# Q_m default: 1 on the pose, 0.1 on linear, 0.01 on angular velocity (justified in config/controller.yaml:
# it moves the adaptation's slowest mode from ~0.3 rad/s to near each DOF's closed-loop damping).
DEFAULT_Q_M = (1.0,) * 6 + (0.1,) * 3 + (0.01,) * 3
PREDICTORS = ("continuous", "sampled")



@njit(cache=True, inline="always")
def _proj1(theta, y, theta_max, eps):
    """Hovakimyan's projection for one DOF (scalar theta): y (1 - f) when f > 0 and pushing outwards."""
    f = ((1.0 + eps) * theta * theta - theta_max * theta_max) / (eps * theta_max * theta_max)
    if f > 0.0 and y * theta > 0.0:
        return y * (1.0 - min(f, 1.0))
    return y


@njit(cache=True)
def _projection(theta, y, theta_max, eps, out):
    for n in range(theta.shape[0]):
        for j in range(6):
            out[n, j] = _proj1(theta[n, j], y[n, j], theta_max[j], eps[j])


def projection(theta, y, theta_max, eps):
    """Hovakimyan's projection operator per DOF for (N, 6) arrays (theta_max, eps per DOF, (6,))."""
    theta = np.ascontiguousarray(np.atleast_2d(theta), dtype=float)
    y = np.ascontiguousarray(np.broadcast_to(y, theta.shape), dtype=float)
    out = np.empty_like(theta)
    _projection(theta, y, np.broadcast_to(np.asarray(theta_max, float), (6,)).copy(),
                np.broadcast_to(np.asarray(eps, float), (6,)).copy(), out)
    return out


@njit(cache=True)
def _l1_step(X, R, att, att_rate, att_coef, att_pt, xhat, sig, ua, kg, tsg, PB, mKT, PhiT, GT, tmax, eps, form, alpha,
             started, feedback, applied, tau_prev, vff, r1, att_new, att_rate_new, xhat_new, sig_new, ua_new, xt_out,
             tau, ulqr, rffp):
    """One control step of the whole batch (see the module docstring for the law, in this order). feedback:
    the predictor's last step is corrected by G dtau, dtau = applied - tau_prev (achieved - commanded wrench of
    that step; the difference taken here, not by numpy in Python: one call per step). vff: add
    the reference velocity feed-forward K_nu r_1_dot to r_ffp."""
    N = X.shape[0]
    xa = np.empty(12)
    xh = np.empty(12)
    v = np.empty(6)
    for n in range(N):
        rn = n if R.shape[0] > 1 else 0
        kn = n if kg.shape[0] > 1 else 0
        gn = n if tsg.shape[0] > 1 else 0
        attenuate_member(n, att, att_rate, R, rn, att_coef, att_pt, r1, att_new, att_rate_new)
        for i in range(12):
            xa[i] = X[n, i]
        for i in range(3, 6):  # angles on the branch nearest r_1
            d = X[n, i] - r1[n, i]
            if abs(d) > np.pi:
                xa[i] = r1[n, i] + ssa_scalar(d)
        for i in range(12):
            xh[i] = xa[i] if not started else xhat[n, i]
            if started and feedback:
                for j in range(6):
                    xh[i] += GT[j, i] * (applied[n, j] - tau_prev[n, j])
            e = xh[i] - xa[i]
            if i >= 3 and i < 6 and abs(e) > np.pi:
                e = ssa_scalar(e)
                xh[i] = xa[i] + e
            xt_out[n, i] = e
        sy = ZERO6   # y = x~ PB and u_lqr = x_a (-K^T): every element summed over i
        su = ZERO6   # in order, the six sums side by side in registers
        for i in range(12):
            sy = axpy6(sy, xt_out[n, i], PB, i)
            su = axpy6(su, xa[i], mKT, i)
        for j in range(6):
            y = sy[j]
            s = sig[n, j]
            s = s + tsg[gn, j] * _proj1(s, y, tmax[j], eps[j])
            s = min(max(s, -tmax[j]), tmax[j])
            sig_new[n, j] = s
            rf = kg[kn, j] * r1[n, j]
            if vff:
                for i in range(6):
                    rf -= mKT[6 + i, j] * att_rate_new[n, i]
            rffp[n, j] = rf
            if form == 0:
                u = 0.5 * (rf - s)
            elif form == 1:
                u = rf - s
            else:
                u = alpha * ua[n, j] + (1.0 - alpha) * (rf - s)
            ua_new[n, j] = u
            acc = su[j]
            ulqr[n, j] = acc
            tau[n, j] = acc + u
            v[j] = u + s
        acc = ZERO12
        for k in range(12):     # x^+ = x^ Phi^T + v G^T: each element summed in order (k, then j), side by side
            acc = axpy12(acc, xh[k], PhiT, k)
        for j in range(6):
            acc = axpy12(acc, v[j], GT, j)
        for i in range(12):
            xhat_new[n, i] = acc[i]


def lyapunov_P(A_m, Q_m) -> np.ndarray:
    """P_m solving A_m^T P + P A_m = -Q_m. scipy's solve_continuous_lyapunov(a, q) solves a X + X a^T = q (what
    python-control's lyap calls without slycot; its import alone would cost the node ~2.7 s of start-up)."""
    Q_m = np.asarray(Q_m, dtype=float)
    P = np.asarray(solve_continuous_lyapunov(np.asarray(A_m, dtype=float).T, -Q_m), dtype=float)
    return 0.5 * (P + P.T)


def dc_gain(A_m, B_m, C=C_ETA) -> np.ndarray:
    """G0 = -C A_m^-1 B_m: steady-state pose per unit of constant input-channel signal."""
    return -C @ np.linalg.solve(A_m, B_m)


def starting_kg(A_m, B_m, form: str = "algebraic", full: bool = False):
    """Documented starting Kg: (I + omega0) G0^-1 = 2 G0^-1 for `algebraic`, G0^-1 for `cancel`/`standard`.

    Returns the diagonal (6,) by default (the paper tunes six numbers), the 6x6 matrix with full=True.
    """
    if form not in FORMS:
        raise ValueError(f"starting_kg: form must be one of {FORMS}, got {form!r}")
    Kg = np.linalg.inv(dc_gain(A_m, B_m))
    if form == "algebraic":
        Kg = 2.0 * Kg
    return Kg if full else np.diag(Kg).copy()


class L1Controller:
    """The modified L1-adaptive controller; see the module docstring for the law. Batch-first, ROS-free."""

    def __init__(self, A_L, B_L, K, Ts: float = 0.1, Kg=None, gamma=None, theta_max=None, eps_theta=0.1,
                 Q_m=None, form: str = "algebraic", predictor: str = "continuous", k_standard: float = 10.0,
                 attenuator_time_constants=PAPER_TIME_CONSTANTS, saturation_feedback: bool = True, batch: int = 1,
                 reference_shaping=None, velocity_feedforward: bool = False):
        A_L = np.asarray(A_L, dtype=float)
        B_L = np.asarray(B_L, dtype=float)
        K = np.asarray(K, dtype=float)
        if A_L.shape != (12, 12) or B_L.shape != (12, 6) or K.shape != (6, 12):
            raise ValueError(f"L1Controller: A_L, B_L, K must be 12x12, 12x6, 6x12; got {A_L.shape}, "
                             f"{B_L.shape}, {K.shape}")
        if not (np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"L1Controller: control period Ts must be > 0, got {Ts!r}")
        if form not in FORMS:
            raise ValueError(f"L1Controller: form must be one of {FORMS}, got {form!r}")
        if predictor not in PREDICTORS:
            raise ValueError(f"L1Controller: predictor must be one of {PREDICTORS}, got {predictor!r}")
        if form == "standard" and not (np.isfinite(k_standard) and k_standard > 0):
            raise ValueError(f"L1Controller: k_standard (filter bandwidth, rad/s) must be > 0, got {k_standard!r}")
        self.Ts = float(Ts)
        self.saturation_feedback = bool(saturation_feedback)
        self.velocity_feedforward = bool(velocity_feedforward)
        self.form = form
        self._form_code = FORMS.index(form)
        self.predictor = predictor
        self.k_standard = float(k_standard)
        self.A_L, self.B_L, self.K = A_L, B_L, K
        self.A_m = A_L - B_L @ K
        self.B_m = B_L
        ev = np.linalg.eigvals(self.A_m)
        if np.max(ev.real) >= 0:
            raise ValueError(f"L1Controller: A_m = A_L - B_L K is not Hurwitz (max Re = {np.max(ev.real):.3g}); "
                             "the LQR gain does not stabilise the linear model")
        self.Ad, self.Bd = zoh(A_L, B_L, self.Ts)
        self.rho_lqr = float(np.abs(np.linalg.eigvals(self.Ad - self.Bd @ K)).max())
        if self.rho_lqr >= 1.0:
            raise ValueError(f"L1Controller: the sampled LQR loop at Ts = {self.Ts} s is unstable "
                             f"(max |z| = {self.rho_lqr:.4f}); design K for the sampled loop (lqr.design: discrete)")
        Q_m = np.asarray(DEFAULT_Q_M if Q_m is None else Q_m, dtype=float)
        if Q_m.shape == (12,):
            Q_m = np.diag(Q_m)
        if Q_m.shape != (12, 12) or not np.allclose(Q_m, Q_m.T) or np.min(np.linalg.eigvalsh(Q_m)) <= 0:
            raise ValueError(f"L1Controller: Q_m must be a symmetric positive definite 12x12 (or 12 positive "
                             f"diagonal entries), got shape {Q_m.shape}")
        self.Q_m = Q_m
        self.P_m = lyapunov_P(self.A_m, Q_m)
        # sigma-hat rate per unit state error: -B_m^T P_m x~, as a right-multiplier of x~ rows (12, 6)
        self._PB = -(self.P_m @ self.B_m)
        if predictor == "continuous":
            self.Phi, self.G = zoh(self.A_m, self.B_m, self.Ts)
        else:
            self.Phi, self.G = self.Ad - self.Bd @ K, self.Bd
        self._PhiT, self._GT = np.ascontiguousarray(self.Phi.T), np.ascontiguousarray(self.G.T)
        self._mKT = np.ascontiguousarray(-K.T)
        self._PB = np.ascontiguousarray(self._PB)
        self.alpha_std = np.exp(-self.k_standard * self.Ts)
        theta_max = np.full(6, 100.0) if theta_max is None else np.asarray(theta_max, dtype=float)
        if theta_max.shape != (6,) or not np.all(np.isfinite(theta_max)) or np.any(theta_max <= 0):
            raise ValueError(f"L1Controller: theta_max must be 6 positive bounds, got {theta_max!r}")
        eps = np.broadcast_to(np.asarray(eps_theta, dtype=float), (6,)).copy()
        if not np.all(np.isfinite(eps)) or np.any(eps <= 0):
            raise ValueError(f"L1Controller: eps_theta (projection tolerance) must be > 0, got {eps_theta!r}")
        self.theta_max, self.eps_theta = theta_max, eps
        # smallest inner-ball radius: below it on every DOF, Proj is the identity and no clipping is needed
        self.attenuator = Attenuator(self.Ts, attenuator_time_constants, batch, **(reference_shaping or {}))
        self._loop_cache = {}
        self._gamma_limits = {}
        self.batch = int(batch)
        self.kg = as_gain(starting_kg(self.A_m, self.B_m, form) if Kg is None else Kg, "Kg", self.batch)
        self.gamma = np.zeros((1, 6))
        self.set_gains(gamma=np.full(6, 0.0) if gamma is None else gamma)
        self.reset(batch)

    # ---- construction from parameters --------------------------------------------------------------------------
    @classmethod
    def from_params(cls, params: dict, vehicle=None, batch: int = 1, src: str = "parameters"):
        """Build from the flat parameter dict of config/controller.yaml (`control_period`, `lqr.*`, `l1.*`,
        `attenuator.*`); `vehicle` is a rov_sim Vehicle / VehicleParams (default: shipped model)."""
        from rov_dp.control.linear_model import linearize
        from rov_dp.control.lqr import lqr_from_params
        from rov_dp.parameters import flatten, get_bool, get_choice, get_float, get_vector
        if any(isinstance(v, dict) for v in params.values()):
            params = flatten(params)
        Ts = get_float(params, "control_period", positive=True, src=src)
        A_L, B_L = linearize(vehicle)
        K = lqr_from_params(params, A_L, B_L, Ts, src=src)
        form = get_choice(params, "l1.form", FORMS, default="cancel", src=src)
        kg_source = get_choice(params, "l1.kg_source", ("dc_gain", "parameter"), default="dc_gain", src=src)
        Kg = get_vector(params, "l1.kg", 6, src=src) if kg_source == "parameter" else None
        return cls(
            A_L, B_L, K, Ts, Kg=Kg,
            gamma=get_vector(params, "l1.gamma", 6, nonneg=True, src=src),
            theta_max=get_vector(params, "l1.theta_max", 6, positive=True, src=src),
            eps_theta=get_vector(params, "l1.eps_theta", 6, positive=True, scalar_ok=True, src=src),
            Q_m=get_vector(params, "l1.q_m", 12, positive=True, src=src),
            form=form,
            predictor=get_choice(params, "l1.predictor", PREDICTORS, default="continuous", src=src),
            k_standard=get_float(params, "l1.k_standard", 10.0, positive=True, src=src),
            attenuator_time_constants=time_constants_from_params(params, src),
            saturation_feedback=get_bool(params, "l1.saturation_feedback", True, src=src),
            reference_shaping=shaping_from_params(params, src),
            # off when unset, like the shaping limits: the feed-forward is meant for a shaped reference
            velocity_feedforward=get_bool(params, "l1.velocity_feedforward", False, src=src),
            batch=batch)

    # ---- state ---------------------------------------------------------------------------------------------------
    def reset(self, batch: int | None = None, r0=None):
        """Fresh episode for `batch` vehicles: s^ = 0, u_a = 0, predictor seeded with the first x_f."""
        if batch is not None:
            self.batch = checked_batch("L1Controller.reset", batch, {"kg": self.kg, "gamma": self.gamma})
        N = self.batch
        self.attenuator.reset(N, r0)
        self.x_hat = np.zeros((N, 12))
        self.sigma_hat = np.zeros((N, 6))
        self.u_a = np.zeros((N, 6))
        self.x_tilde = np.zeros((N, 12))
        self.r_1 = self.attenuator.r_1
        self._started = False
        self._tau = np.zeros((N, 6))    # the last commanded wrench (saturation feedback)
        z = np.zeros((N, 6))
        self.diagnostics = {"lqr": z, "adaptive": z.copy(), "sigma_hat": z.copy(), "r_ffp": z.copy(),
                            "r_1": self.r_1}

    # ---- gains ---------------------------------------------------------------------------------------------------
    def set_gains(self, kg=None, gamma=None):
        """Change Kg and/or Gamma at run time ((6,) or (batch, 6)); refused with ValueError if invalid or if
        Gamma makes the discrete adaptation loop unstable (the message gives the limits)."""
        new_kg = self.kg if kg is None else as_gain(kg, "Kg", self.batch)
        new_gamma = self.gamma if gamma is None else as_gain(gamma, "gamma", self.batch, nonneg=True)
        if gamma is not None:
            for row in np.unique(new_gamma, axis=0):
                rho = self.loop_radius(row)
                if rho >= 1.0:
                    lim = self.gamma_limits()
                    c = self.gamma_scale_limit(row)
                    raise ValueError(
                        f"gamma {row.tolist()} makes the discrete adaptation loop unstable at Ts = {self.Ts} s "
                        f"(spectral radius {rho:.4f} >= 1). Per-DOF limits (others not adapting): "
                        f"{np.round(lim, 6).tolist()}; this gamma is stable only when scaled below {c:.6g}x, "
                        f"i.e. {np.round(c * row, 6).tolist()}")
        self.kg, self.gamma = new_kg, new_gamma
        self._ts_gamma = self.Ts * new_gamma

    # ---- linear loop analysis ------------------------------------------------------------------------------------
    def _plant(self, thrusters):
        """(A_p, B_p, C_x) of the sampled plant in the loop: the linear model, or with K_th(s) = num/den on
        every wrench channel (thrusters = (num, den)); C_x picks x = [eta; nu] out of the plant state."""
        key = None if thrusters is None else (tuple(np.ravel(thrusters[0])), tuple(np.ravel(thrusters[1])))
        if key not in self._loop_cache:
            if thrusters is None:
                Ap, Bp = self.Ad, self.Bd
            else:
                from rov_dp.control.lqr import augment_thrusters
                Ap, Bp = zoh(*augment_thrusters(self.A_L, self.B_L, *thrusters), self.Ts)
            Cx = np.zeros((12, Ap.shape[0]))
            Cx[:, :12] = np.eye(12)
            self._loop_cache[key] = (Ap, Bp, Cx)
        return self._loop_cache[key]

    def loop_matrix(self, gamma, thrusters=None) -> np.ndarray:
        """Linear discrete loop (no projection, r = 0, no disturbance) of the sampled plant under this controller.

        State [x_p, x^_a (12), s^ (6), u_a (6, standard form only)], x_p = plant state (x, plus the thruster
        states when thrusters = (num, den)). Ordering as in update(): x~ = x^ - x; s^+ = s^ - Ts Gamma B^T P x~;
        u_a from the form; tau = -K x + u_a; x_p+ = A_p x_p + B_p tau; x^+ = Phi x^ + G (u_a + s^).
        DOFs with Gamma_i = 0 keep s^_i constant, a pure eigenvalue at 1 outside the adaptation loop, so those
        s^_i are removed from the state.
        """
        Ap, Bp, Cx = self._plant(thrusters)
        gamma = np.asarray(gamma, dtype=float).reshape(6)
        L = gamma[:, None] * (self.Ts * (-self._PB.T))      # s^+ = s^ - L (x^ - x)
        I6 = np.eye(6)
        # u_a = Ms s^+ + Mu u_a_prev (r = 0)
        if self.form == "algebraic":
            Ms, Mu = -0.5 * I6, np.zeros((6, 6))
        elif self.form == "cancel":
            Ms, Mu = -I6, np.zeros((6, 6))
        else:
            Ms, Mu = -(1.0 - self.alpha_std) * I6, self.alpha_std * I6
        npl = Ap.shape[0]
        ih, isg, iu = npl, npl + 12, npl + 18
        n = npl + 24
        S = np.zeros((6, n))                      # s^+ as a row block of the state
        S[:, :npl] = L @ Cx
        S[:, ih:isg] = -L
        S[:, isg:iu] = I6
        U = Ms @ S
        U[:, iu:] += Mu
        F = np.zeros((n, n))
        F[:npl, :npl] = Ap - Bp @ self.K @ Cx
        F[:npl] += Bp @ U
        F[ih:isg, ih:isg] = self.Phi
        F[ih:isg] += self.G @ (U + S)
        F[isg:iu] = S
        F[iu:] = U
        keep = [i for i in range(n) if not (isg <= i < iu and gamma[i - isg] == 0.0)]
        if self.form != "standard":
            keep = [i for i in keep if i < iu]  # u_a is not a state of the static forms
        return F[np.ix_(keep, keep)]

    def loop_radius(self, gamma, thrusters=None) -> float:
        """Spectral radius of the linear loop for one Gamma (6,); < 1 is stable."""
        return float(np.abs(np.linalg.eigvals(self.loop_matrix(gamma, thrusters))).max())

    def gamma_scale_limit(self, gamma, thrusters=None, tol: float = 1e-6) -> float:
        """Largest c with c * gamma stable (radius < 1), by halving/doubling then bisection; inf if none."""
        gamma = np.asarray(gamma, dtype=float).reshape(6)
        if not np.any(gamma > 0):
            return np.inf
        hi = 1.0
        while self.loop_radius(hi * gamma, thrusters) >= 1.0 and hi > 1e-12:
            hi *= 0.5
        lo, hi = hi, 2.0 * hi
        while self.loop_radius(hi * gamma, thrusters) < 1.0:
            lo, hi = hi, 2.0 * hi
            if hi > 1e15:
                return np.inf
        while (hi - lo) > tol * lo:
            mid = 0.5 * (lo + hi)
            if self.loop_radius(mid * gamma, thrusters) < 1.0:
                lo = mid
            else:
                hi = mid
        return lo

    def gamma_limits(self, thrusters=None) -> np.ndarray:
        """(6,) per-DOF Gamma_i at which the loop's spectral radius reaches 1 (only DOF i adapting)."""
        key = None if thrusters is None else (tuple(np.ravel(thrusters[0])), tuple(np.ravel(thrusters[1])))
        if key not in self._gamma_limits:
            self._gamma_limits[key] = np.array([self.gamma_scale_limit(np.eye(6)[i], thrusters) for i in range(6)])
        return self._gamma_limits[key]

    # ---- the control law -----------------------------------------------------------------------------------------
    def update(self, x_f, r, tau_applied=None) -> np.ndarray:
        """tau (N, 6) from the filtered state x_f (N, 12) and the raw set-point eta_r r (N, 6) or (6,).

        tau_applied (N, 6): the wrench the allocation achieved for the previous tau (Allocation.tau_achieved);
        with saturation_feedback the predictor uses it instead of the commanded one (module docstring)."""
        X = np.asarray(x_f, dtype=float)
        if X.shape != (self.batch, 12):
            raise ValueError(f"L1Controller.update: x_f must have shape ({self.batch}, 12), got {X.shape}")
        X = kernel_array(X)
        R = as_reference(r, self.batch, "L1Controller.update")
        feedback = self.saturation_feedback and tau_applied is not None and self._started
        applied = self._tau
        if feedback:
            applied = kernel_array(tau_applied)
            if applied.shape != (self.batch, 6):
                raise ValueError(f"L1Controller.update: tau_applied must have shape ({self.batch}, 6), "
                                 f"got {applied.shape}")
        att = self.attenuator
        N = self.batch
        r1, att_new, att_rate, ua, s, u_lqr, r_ffp, tau = np.empty((8, N, 6))   # C-contiguous rows: one kernel type
        xh, xt = np.empty((2, N, 12))
        _l1_step(X, R, att.state, att.rate, att.coef, att.passthrough, self.x_hat, self.sigma_hat, self.u_a, self.kg,
                 self._ts_gamma, self._PB, self._mKT, self._PhiT, self._GT, self.theta_max, self.eps_theta,
                 self._form_code, self.alpha_std, self._started, feedback, applied, self._tau,
                 self.velocity_feedforward, r1, att_new, att_rate, xh, s, ua, xt, tau, u_lqr, r_ffp)
        self._started = True
        self._tau = tau
        att.state, att.rate, att.r_1 = att_new, att_rate, r1
        self.x_hat, self.sigma_hat, self.u_a, self.x_tilde, self.r_1 = xh, s, ua, xt, r1
        # r_1: the shaped reference the loop followed, so a bag's analysis takes it as recorded (it cannot rebuild
        # the rate / acceleration limits of this controller's parameters from the set-point alone)
        self.diagnostics = {"lqr": u_lqr, "adaptive": ua, "sigma_hat": s, "r_ffp": r_ffp, "r_1": r1}
        return tau
