"""Reference attenuators At(s) of the paper's Eq. (6), discretised exactly at the control period, batch-first.

    At_(x,y,z)(s) = 0.1 / (0.05 s + 0.1) = 1 / (0.5 s + 1)      (time constant 0.5 s)
    At_(phi,theta,psi)(s) = 0.1 / (0.4 s + 0.1) = 1 / (4 s + 1)  (time constant 4 s)

Each channel is a unity-DC-gain first-order lag 1/(T s + 1). Exact ZOH discretisation at Ts:
    r_1[k+1] = a r_1[k] + (1 - a) r[k],   a = exp(-Ts / T)   (T = 0 means pass-through: r_1[k] = r[k])
`update(r[k])` returns r_1[k], the exact sample of the continuous filter's output at t_k for a reference held
over each period (the output of a strictly proper filter does not jump when its input does), then advances.
So a step set at t = 0 gives r_1 = 0 at t = 0 and 1 - e^{-t/T} at every later sample, as in continuous time.

Angles (indices 3..5) are filtered on the circle: the filter advances by (1 - a) ssa(r - r_1) and r_1 is
wrapped to (-pi, pi], so a yaw reference crossing +-pi turns the short way round.

Reference shaping (optional per channel, `max_rate` v_max and `max_acceleration` a_max, 0 = no limit): the
reference never asks for a speed or an acceleration the thrusters cannot give (config/controller.yaml derives
the numbers from the thrust capability). Per channel, with e = r - r_1[k] and the filter's own step b e:
    v_des   = b e / Ts                                 the first-order lag's speed over the step (Eq. 6)
    v_des   = clip(v_des, -v_max, v_max)               rate limit
    v_des   = sign(v_des) min(|v_des|, sqrt(2 a_max |e|))   braking curve: it can still stop at r with a_max
    v[k+1]  = v[k] + clip(v_des - v[k], -a_max Ts, a_max Ts)   acceleration limit
    r_1[k+1] = r_1[k] + Ts v[k+1]
A channel with both limits 0 is the exact Eq. (6) update above (bit for bit); the shaped one equals it as long
as neither limit binds (v = b e / Ts, r_1 + Ts v = r_1 + b e). The braking curve keeps the shaped r_1 from
overshooting a step (the accelerations needed along it are at most a_max).

The per-member step `attenuate_member` is a numba function so that the L1 controller's fused step kernel calls
the same code (one implementation); `Attenuator.update` runs it over the batch.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from rov_sim.attitude import ssa
from rov_sim.gnc import ssa_scalar
from rov_sim.numba_arrays import kernel_array

__all__ = ["Attenuator", "PAPER_TIME_CONSTANTS", "attenuate_member", "shaping_from_params"]

# Eq. (6): 0.05/0.1 = 0.5 s for x, y, z and 0.4/0.1 = 4 s for phi, theta, psi.
PAPER_TIME_CONSTANTS = (0.5, 0.5, 0.5, 4.0, 4.0, 4.0)


@njit(cache=True, inline="always")
def attenuate_member(n, state, rate, r, rn, coef, passthrough, r1, state_new, rate_new):
    """One member's step: r1[n] = state[n] (or r for pass-through), state_new[n], rate_new[n] = next state and
    reference speed. coef (5, 6): rows a, b, v_max, a_max (0 = no limit), Ts."""
    for j in range(6):
        out = r[rn, j] if passthrough[j] else state[n, j]
        r1[n, j] = out
        e = r[rn, j] - out
        if j >= 3 and abs(e) > np.pi:
            e = ssa_scalar(e)
        vmax, amax = coef[2, j], coef[3, j]
        if vmax > 0.0 or amax > 0.0:
            ts = coef[4, j]
            v = coef[1, j] * e / ts
            if vmax > 0.0:
                v = min(max(v, -vmax), vmax)
            if amax > 0.0:
                brake = np.sqrt(2.0 * amax * abs(e))
                v = min(max(v, -brake), brake)
                dv = min(max(v - rate[n, j], -amax * ts), amax * ts)
                v = rate[n, j] + dv
            rate_new[n, j] = v
            nxt = out + ts * v
        else:
            rate_new[n, j] = coef[1, j] * e / coef[4, j]
            nxt = out + coef[1, j] * e
        if j >= 3 and abs(nxt) > np.pi:
            nxt = ssa_scalar(nxt)
        state_new[n, j] = nxt


@njit(cache=True)
def _attenuate(state, rate, r, coef, passthrough, r1, state_new, rate_new):
    multi = r.shape[0] > 1
    for n in range(state.shape[0]):
        attenuate_member(n, state, rate, r, n if multi else 0, coef, passthrough, r1, state_new, rate_new)


def as_reference(r, batch, who):
    """(6,) or (N, 6) reference -> contiguous, writable (1, 6) or (N, 6) float array (rov_sim.numba_arrays), with
    a clear error otherwise."""
    r = np.asarray(r, dtype=float)
    if r.ndim == 1:
        r = r[None, :]
    if r.ndim != 2 or r.shape[1] != 6 or r.shape[0] not in (1, batch):
        raise ValueError(f"{who}: reference must have shape (6,) or ({batch}, 6), got {np.shape(r)}")
    return kernel_array(r)


def _limits(value, name):
    v = np.zeros(6) if value is None else np.asarray(value, dtype=float)
    if v.shape != (6,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(f"Attenuator: {name} must be 6 non-negative numbers (0 = no limit), got {value!r}")
    return v


class Attenuator:
    """Six first-order reference lags for eta_r, exact at Ts, optionally rate- and acceleration-limited
    (module docstring); state (N, 6) = the next r_1, rate (N, 6) = its speed."""

    def __init__(self, Ts: float, time_constants=PAPER_TIME_CONSTANTS, batch: int = 1, max_rate=None,
                 max_acceleration=None):
        if not (np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Attenuator: control period Ts must be > 0, got {Ts!r}")
        tc = np.asarray(time_constants, dtype=float)
        if tc.shape != (6,) or not np.all(np.isfinite(tc)) or np.any(tc < 0):
            raise ValueError(f"Attenuator: time_constants must be 6 non-negative numbers [s], got {time_constants!r}")
        self.Ts = float(Ts)
        self.time_constants = tc
        self.max_rate = _limits(max_rate, "max_rate")
        self.max_acceleration = _limits(max_acceleration, "max_acceleration")
        # a shaped channel is never a pass-through: the limits act on r_1's own motion
        self.passthrough = (tc == 0) & (self.max_rate == 0) & (self.max_acceleration == 0)
        self.a = np.where(tc == 0, 0.0, np.exp(-self.Ts / np.where(tc == 0, 1.0, tc)))
        self.b = 1.0 - self.a
        self.coef = np.ascontiguousarray(np.stack([self.a, self.b, self.max_rate, self.max_acceleration,
                                                   np.full(6, self.Ts)]))
        self.reset(batch)

    def reset(self, batch: int = 1, r0=None):
        """Start at rest at r0 ((6,) or (N, 6); default the origin, the paper's starting condition)."""
        if int(batch) < 1:
            raise ValueError(f"Attenuator.reset: batch must be >= 1, got {batch!r}")
        self.batch = int(batch)
        self.state = np.zeros((self.batch, 6))
        if r0 is not None:
            self.state[:] = as_reference(r0, self.batch, "Attenuator.reset")
        self.state[:, 3:6] = ssa(self.state[:, 3:6])
        self.rate = np.zeros((self.batch, 6))
        self.r_1 = self.state.copy()

    def update(self, r) -> np.ndarray:
        """r (N, 6) or (6,) raw set-point eta_r -> r_1 (N, 6), the attenuated reference at this sample."""
        r = as_reference(r, self.batch, "Attenuator.update")
        r1, nxt, rate = np.empty((3, self.batch, 6))   # C-contiguous rows: one kernel type
        _attenuate(self.state, self.rate, r, self.coef, self.passthrough, r1, nxt, rate)
        self.state, self.rate, self.r_1 = nxt, rate, r1
        return r1


def time_constants_from_params(params: dict, src: str = "parameters"):
    """The shared `attenuator.time_constants` parameter (both controllers read it), default Eq. (6)'s."""
    from rov_dp.parameters import get_vector
    return get_vector(params, "attenuator.time_constants", 6, default=list(PAPER_TIME_CONSTANTS), nonneg=True,
                      src=src)


def shaping_from_params(params: dict, src: str = "parameters") -> dict:
    """The shared `attenuator.max_rate` and `attenuator.max_acceleration` (0 = no limit, the default: Eq. 6 as
    printed) as Attenuator keyword arguments."""
    from rov_dp.parameters import get_vector
    return {"max_rate": get_vector(params, "attenuator.max_rate", 6, default=[0.0] * 6, nonneg=True, src=src),
            "max_acceleration": get_vector(params, "attenuator.max_acceleration", 6, default=[0.0] * 6, nonneg=True,
                                           src=src)}
