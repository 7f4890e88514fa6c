"""What the offline loop records at each control step: (K, N, width) buffers written row by row, returned
batch-first (N, K, width), with non-finite values forward-filled so outputs never hold NaN.

Signals (N = batch, K = control steps): eta_true, nu_true (= x(t_k), before the command acts), x_filtered (after
the filter's update at t_k), reference, r_1, tau and its parts, V, tau_achieved, current V_c(t_k) (N, K, 6/12/8/3),
thrust (the mean force each thruster produced over [t_k, t_k + Ts)), ok_t (N, K). J_GA's inputs (r_1 and the
filter's x, y, z) are always kept: the tuner records nothing else.
"""
from __future__ import annotations

import numpy as np

# controller diagnostics: (key of ctrl.diagnostics, recorded signal name)
CONTROLLER_PARTS = {"l1": (("lqr", "tau_lqr"), ("adaptive", "tau_adaptive"), ("sigma_hat", "sigma_hat"),
                           ("r_ffp", "r_ffp")),
                    "pid": (("p", "tau_p"), ("i", "tau_i"), ("d", "tau_d"))}
COMMON_SIGNALS = ("eta_true", "nu_true", "x_filtered", "reference", "r_1", "tau", "tau_achieved", "V", "thrust",
                  "current", "ok_t")


def signal_names(controller: str) -> list[str]:
    return list(COMMON_SIGNALS) + [name for _, name in CONTROLLER_PARTS[controller]]


def selected(record, controller: str) -> set[str]:
    """The signal names `record` asks for: True (all), False/None (none) or an iterable of names."""
    known = signal_names(controller)
    if record is True:
        return set(known)
    if record is False or record is None:
        return set()
    names = set(record)
    unknown = names - set(known)
    if unknown:
        raise ValueError(f"record: unknown signal(s) {sorted(unknown)}; known {known}")
    return names


class Recording:
    """Buffers of the selected signals for K steps of N members; attributes are None for signals not recorded
    (so the loop tests one attribute per signal per step, nothing more)."""

    def __init__(self, names: set[str], controller: str, K: int, N: int, n_thrusters: int):
        widths = {"x_filtered": 12, "V": n_thrusters, "thrust": n_thrusters, "current": 3}
        both = {"eta_true", "nu_true"} <= names    # one write of x per step: eta and nu are views of x_true
        self.buffers = {n: np.zeros((K, N, widths.get(n, 6))) for n in names
                        if n != "ok_t" and not (both and n in ("eta_true", "nu_true"))}
        self.x_true = np.zeros((K, N, 12)) if both else None
        if both:
            self.buffers["eta_true"], self.buffers["nu_true"] = self.x_true[..., :6], self.x_true[..., 6:]
        if "ok_t" in names:
            self.buffers["ok_t"] = np.ones((K, N), dtype=bool)
        get = self.buffers.get
        self.eta, self.nu = (None, None) if both else (get("eta_true"), get("nu_true"))
        self.x_f, self.ref, self.r_1 = get("x_filtered"), get("reference"), get("r_1")
        self.tau, self.achieved, self.V, self.thrust = get("tau"), get("tau_achieved"), get("V"), get("thrust")
        self.current, self.ok = get("current"), get("ok_t")
        self.parts = [(key, self.buffers[name]) for key, name in CONTROLLER_PARTS[controller] if name in names]
        # J_GA (Eq. 25): attenuated reference and filter output in x, y, z; views of r_1 / x_filtered when those
        # are recorded (written once), own buffers otherwise (the tuner records nothing else)
        self._own_j_r1, self._own_j_yf = self.r_1 is None, self.x_f is None
        self.j_r1 = np.zeros((K, N, 3)) if self._own_j_r1 else self.r_1[..., :3]
        self.j_yf = np.zeros((K, N, 3)) if self._own_j_yf else self.x_f[..., :3]

    def control(self, k, x, x_f, r, r_1, tau, tau_achieved, V, diagnostics) -> None:
        """The values of control step k, before the plant moves (steps 1-4 of the loop)."""
        if self._own_j_r1:
            self.j_r1[k] = r_1[:, :3]
        if self._own_j_yf:
            self.j_yf[k] = x_f[:, :3]
        if self.x_true is not None:
            self.x_true[k] = x
        if self.eta is not None:
            self.eta[k] = x[:, :6]
        if self.nu is not None:
            self.nu[k] = x[:, 6:]
        if self.x_f is not None:
            self.x_f[k] = x_f
        if self.ref is not None:
            self.ref[k] = r
        if self.r_1 is not None:
            self.r_1[k] = r_1
        if self.tau is not None:
            self.tau[k] = tau
        if self.achieved is not None:
            self.achieved[k] = tau_achieved
        if self.V is not None:
            self.V[k] = V
        for key, arr in self.parts:
            arr[k] = diagnostics[key]

    def batch_first(self) -> dict:
        """{name: (N, K, ...) array}, non-finite values forward-filled."""
        return {name: sanitize(np.ascontiguousarray(np.swapaxes(arr, 0, 1))) for name, arr in self.buffers.items()}


def sanitize(a: np.ndarray) -> np.ndarray:
    """Forward-fill non-finite values along the time axis (1) with each member's last finite value (0 before)."""
    if a.dtype.kind != "f" or np.isfinite(a).all():
        return a
    bad = ~np.isfinite(a)
    idx = np.where(~bad, np.arange(a.shape[1]).reshape((1, -1) + (1,) * (a.ndim - 2)), 0)
    np.maximum.accumulate(idx, axis=1, out=idx)
    out = np.take_along_axis(a, idx, axis=1)
    return np.where(np.isfinite(out), out, 0.0)
