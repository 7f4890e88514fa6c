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


_CHUNK = 64   # control steps whose arrays are held before one stacked copy into the buffers
# control()'s array arguments, by position
_SOURCES = ("x", "x_f", "r", "r_1", "tau", "tau_achieved", "V")
_FROM = {"eta_true": ("x", slice(0, 6)), "nu_true": ("x", slice(6, 12)), "x_filtered": ("x_f", slice(None)),
         "reference": ("r", slice(None)), "r_1": ("r_1", slice(None)), "tau": ("tau", slice(None)),
         "tau_achieved": ("tau_achieved", slice(None)), "V": ("V", slice(None))}


class Recording:
    """Buffers of the selected signals for K steps of N members; attributes are None for signals not recorded
    (so the loop tests one attribute per signal per step, nothing more).

    `control` keeps its arrays by reference and copies them into the buffers every _CHUNK steps (one concatenation
    per source instead of a row write per signal and step: ~0.4 us of Python per signal and step saved, issue 17).
    So the caller hands over arrays nobody writes afterwards: the loop passes its copy of the plant state, and
    every other source is a new array each step (the filter's, controller's and allocator's outputs). `finish`
    copies what is held; the outputs are read after it."""

    def __init__(self, names: set[str], controller: str, K: int, N: int, n_thrusters: int):
        widths = {"x_filtered": 12, "V": n_thrusters, "thrust": n_thrusters, "current": 3}
        self.buffers = {n: np.zeros((K, N, widths.get(n, 6))) for n in names if n != "ok_t"}
        if "ok_t" in names:
            self.buffers["ok_t"] = np.ones((K, N), dtype=bool)
        get = self.buffers.get
        self.thrust, self.current, self.ok = get("thrust"), get("current"), get("ok_t")   # written by the loop
        self.j_r1 = np.zeros((K, N, 3))   # J_GA (Eq. 25): attenuated reference and filter output in x, y, z
        self.j_yf = np.zeros((K, N, 3))
        sinks = {src: [] for src in _SOURCES}            # source -> [(buffer, columns)]
        sinks["r_1"].append((self.j_r1, slice(0, 3)))
        sinks["x_f"].append((self.j_yf, slice(0, 3)))
        for name, (src, cols) in _FROM.items():
            if name in names:
                sinks[src].append((self.buffers[name], cols))
        self._args = [(i, [], sinks[src]) for i, src in enumerate(_SOURCES) if sinks[src]]
        self._parts = [(key, [], [(self.buffers[name], slice(None))]) for key, name in CONTROLLER_PARTS[controller]
                       if name in names]
        self._k0 = 0        # first step held
        self._held = 0

    def control(self, k, x, x_f, r, r_1, tau, tau_achieved, V, diagnostics) -> None:
        """The values of control step k, before the plant moves (steps 1-4 of the loop); steps come in order."""
        args = (x, x_f, r, r_1, tau, tau_achieved, V)
        for i, held, _ in self._args:
            held.append(args[i])
        for key, held, _ in self._parts:
            held.append(diagnostics[key])
        if self._held == 0:
            self._k0 = k
        self._held += 1
        if self._held == _CHUNK:
            self.finish()

    def finish(self) -> None:
        """Copy the held steps into the buffers."""
        if not self._held:
            return
        k0, k1 = self._k0, self._k0 + self._held
        for _, held, sinks in self._args + self._parts:
            shape = held[0].shape
            if all(a.shape == shape for a in held):     # one concatenation (np.stack costs ~3x as much)
                a = np.concatenate(held).reshape((len(held),) + ((1,) + shape if len(shape) == 1 else shape))
                for buf, cols in sinks:
                    buf[k0:k1] = a[..., cols]        # a (width,) source: one row for every member
            else:
                for k, a in enumerate(held, k0):
                    for buf, cols in sinks:
                        buf[k] = a[..., cols]
            held.clear()
        self._held = 0

    def batch_first(self) -> dict:
        """{name: (N, K, ...) array}, non-finite values forward-filled."""
        self.finish()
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
