"""The offline closed loop: plant + current + faults + sensors + Kalman filter + controller + allocation, batch-first.

`simulate(...)` runs a scenario (default config/scenario_paper.yaml) for a batch of N vehicles with the same code
the ROS nodes run on one vehicle, and returns every signal as numpy arrays on the control grid t_k = k Ts. Its
parts: `build` (controller, filter, allocator: reusable), `_world` (plant, current, faults, sensors),
`control_step` (ONE step, in the order below: the function the node graph's order is checked against, by
test/system/test_graph.py), `Recording` (rov_dp.simulation.recording). The GA tuner calls it with its whole population (per-member gains through `overrides`, e.g.
kg (N, 6)) and common random numbers (one current and one sensor-noise realisation for the whole batch).

Order of operations (`control_step`; docs/design.md §3: the ROS graph in lockstep reproduces it exactly). Plant step dt,
control period Ts = n_sub dt. At control step k, t_k = k Ts, with the plant state x(t_k):
  1. sensors:    measurements due at t_k from x(t_k) (SensorSuite.step, then the fault filter).
  2. Kalman:     KalmanFilter.fuse(t_k, measurements delivered at t_k, wrench in force since the filter's last
                 time (tau_achieved of the previous command; 0 before the first)): each measurement is fused at
                 its acquisition time (Measurement.t; a delayed sensor's is earlier: the filter rewinds its
                 history and replays, rov_dp.estimation.kalman), the estimate is brought to t_k and read. A ROS
                 filter node in lockstep collects the messages delivered at t_k before it publishes its estimate,
                 and fuses them the same way.
  3. controller: tau_k = ctrl.update(x_f(t_k), r(t_k), tau_achieved_{k-1}) (r the raw set-point; the
                 controller attenuates it; the achieved wrench of the previous command keeps the L1's predictor
                 and the PID's integrals from winding up while the thrusters saturate).
  4. allocation: V_k = alloc(tau_k) in [-1, 1], and tau_achieved_k = T F(V_k).
  5. plant:      for j = 0 .. n_sub-1, t = t_k + j dt: if j > 0, steps 1-2 at t (sensors are due on the plant
                 grid; the filter fuses them with tau_achieved_k, read at the next control step); then
                 plant.step(V_k, V_c(t) [fault override], fault efficiency / tau_ext at t). V_k is held over
                 [t_k, t_k + Ts): the command computed from the data up to t_k acts over the period after t_k.
Recorded at t_k: eta_true, nu_true (= x(t_k), before the command acts), x_filtered (after step 2), reference,
r_1, tau and its parts, V, tau_achieved, current V_c(t_k); `thrust` is the mean force each thruster actually
produced over [t_k, t_k + Ts) (the plant's thruster model with its lag). `x_final` is x(K Ts).

Divergence: a member whose plant step gave a non-finite state (Plant(on_singular='flag'): the plant integrates a
unit quaternion and has no attitude singularity) or whose state turns non-finite or implausibly large (|position| > 1 km, |linear speed| > 20 m/s, |rate| > 50 rad/s: ~30x the
vehicle's 0.73 m/s top speed) during a control period is marked not ok from then on and frozen at its state at
the start of that period with its thrusters idle; its recorded values hold their last finite values. Outputs
never contain NaN.

Periods: Ts = the `control_period` argument, else for the PID its `pid.control_period` parameter (5 ms: Table 2
is unstable at 0.1 s, see config/controller.yaml), else the scenario's control_period (0.1 s). The plant step is
the scenario's dt (0.01 s) unless Ts is not a multiple of it; then dt = Ts / max(1, round(Ts / dt)) (e.g. 5 ms
for the 5 ms PID). The sensors keep their profile rates (default profile: every sensor at 10 Hz), so a 200 Hz
PID runs on the filter's predictions between 10 Hz measurements.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from rov_sim.faults import FaultSchedule, FaultySensorSuite
from rov_sim.plant import Plant
from rov_sim.scenario import Scenario, load_scenario
from rov_sim.sensors import member_seeds
from rov_sim.time_grid import Grid, control_steps, plant_substeps, sensors_on_control_grid
from rov_sim.vehicle_params import load_vehicle

from rov_dp.allocation.allocator import DEFAULT_METHOD, ThrusterAllocator
from rov_dp.contract import DOF_NAMES  # noqa: F401 (part of the API)
from rov_dp.parameters import load_ros_params
from rov_dp.simulation.recording import Recording, selected
from rov_dp.simulation.stability import format_stability, stability_report  # noqa: F401 (part of the API)

__all__ = ["simulate", "build", "stability_report", "format_stability", "summary", "CONTROLLERS", "DOF_NAMES"]

CONTROLLERS = ("l1", "pid")
# divergence limits (see module docstring)
MAX_POSITION = 1e3      # m
MAX_SPEED = 20.0        # m/s
MAX_RATE = 50.0         # rad/s
_GAIN_KEYS = {
    "l1": {"kg": "kg", "l1.kg": "kg", "gamma": "gamma", "l1.gamma": "gamma"},
    "pid": {"P": "P", "I": "I", "D": "D", "N": "N", "pid.p": "P", "pid.i": "I", "pid.d": "D", "pid.n": "N"},
}


@dataclass
class Setup:
    """Everything a run needs, built once by `build` (reusable across runs with the same configuration)."""
    scenario: Scenario
    controller_type: str
    ctrl: object
    kf: object
    allocator: ThrusterAllocator
    Ts: float
    dt: float
    n_sub: int
    params: dict
    vehicle: object
    worlds: dict = field(default_factory=dict)   # cached (plant, current, faults, sensors) per (N, seed, noise)


def _split_overrides(kind, overrides):
    """(parameter overrides, gain overrides) from the user's overrides dict."""
    params, gains = {}, {}
    for key, val in (overrides or {}).items():
        g = _GAIN_KEYS[kind].get(key)
        arr = np.asarray(val) if not isinstance(val, str) else None
        if g is not None and arr is not None and arr.ndim == 2:
            gains[g] = arr                          # per-member gains (N, 6): set after construction
        elif g is not None:
            params[{"kg": "l1.kg", "gamma": "l1.gamma", "P": "pid.p", "I": "pid.i", "D": "pid.d",
                     "N": "pid.n"}.get(key, key)] = np.asarray(val, dtype=float).tolist()
            if g == "kg":
                params["l1.kg_source"] = "parameter"
        else:
            params[key] = val.tolist() if isinstance(val, np.ndarray) else val
    return params, gains


def build(scenario=None, controller: str = "l1", batch: int = 1, overrides=None, control_period=None,
          plant_dt=None, controller_params="controller.yaml", kalman_params="kalman.yaml",
          allocation: str = DEFAULT_METHOD, failed_thrusters=None, vehicle=None) -> Setup:
    """Construct scenario, controller, Kalman filter and allocator for `simulate` (see its arguments)."""
    from rov_dp.estimation.kalman import KalmanFilter
    from rov_dp.control.linear_model import linearize
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario or "scenario_paper.yaml")
    params = dict(load_ros_params(controller_params, node="controller")) if isinstance(controller_params, str) \
        else dict(controller_params)
    p_over, gains = _split_overrides(controller, overrides)
    params.update(p_over)
    if control_period is not None:
        Ts = float(control_period)
    elif controller == "pid" and "pid.control_period" in params:
        Ts = float(params["pid.control_period"])
    else:
        Ts = float(sc.control_period)
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"control period must be > 0, got {Ts!r}")
    params["control_period"] = Ts
    params["pid.control_period"] = Ts
    n_sub = plant_substeps(Ts, sc.dt, plant_dt)
    dt = Ts / n_sub
    vp = vehicle if vehicle is not None else load_vehicle()
    src = f"{controller_params} (+ overrides)" if isinstance(controller_params, str) else "controller parameters"
    if controller == "l1":
        from rov_dp.control.l1 import L1Controller
        ctrl = L1Controller.from_params(params, vehicle=vp, batch=batch, src=src)
    else:
        from rov_dp.control.pid import PIDController
        ctrl = PIDController.from_params(params, batch=batch, src=src)
    if gains:
        for g, arr in gains.items():
            if arr.shape[0] != batch:
                raise ValueError(f"override {g!r} has {arr.shape[0]} rows, batch is {batch}")
        ctrl.set_gains(**gains)
    A_L, B_L = linearize(vp)
    kparams = dict(load_ros_params(kalman_params, node="kalman")) if isinstance(kalman_params, str) \
        else dict(kalman_params)
    kparams["prediction_period"] = Ts
    kf = KalmanFilter.from_params(kparams, A_L, B_L, batch=batch, src=str(kalman_params), vehicle=vp)
    alloc = ThrusterAllocator(vp, method=allocation, failed=failed_thrusters)
    return Setup(sc, controller, ctrl, kf, alloc, Ts, dt, n_sub, params, vp)


def _constant_between_control_steps(current, faults, sensors, n_sub: int, dt: float) -> float:
    """The time from which no input of the plant or the filter changes strictly inside a control period (inf if
    never): the current no longer changes (its `steady_from`: 0 for a constant one, the end of a ramp), no fault
    events, and every sensor without delay and sampled on the control grid only (rov_sim.time_grid.sensors_on_control_grid)."""
    steady_from = getattr(current, "steady_from", math.inf)
    if not faults.empty:
        return math.inf
    spec = getattr(sensors, "spec", {})
    if all(s.get("delay", 0.0) == 0.0 for s in spec.values()) and sensors_on_control_grid(spec, n_sub, dt):
        return steady_from
    return math.inf


def _deterministic_world(sc: Scenario) -> int:
    """Per-member seeds reach the sensor noise only: refuse a scenario whose current or faults draw random numbers
    of their own (one stream for the batch would not be each member's seed); their seed is then unused (0)."""
    random_events = sorted({e["type"] for e in sc.events if e["type"] == "noise_burst"})
    if sc.current.get("type") == "gauss_markov" or random_events:
        what = "a gauss_markov current" if sc.current.get("type") == "gauss_markov" else "noise_burst events"
        raise ValueError(f"per-member seeds need a scenario without random streams besides the sensors' "
                         f"(this one has {what}); give one seed for the batch")
    return 0


def _world(setup: Setup, N: int, seed, common_noise: bool):
    """(plant, current, faults, sensors) for a run, reset to the scenario's start; cached on the setup.
    seed: an int, or a tuple of one seed per member (sensors.member_seeds)."""
    from rov_sim.currents import make_current
    from rov_sim.sensors import SensorSuite
    sc, dt = setup.scenario, setup.dt
    key = (N, seed, common_noise)
    cache = setup.worlds
    w = cache.get(key)
    if w is None:
        plant = Plant(setup.vehicle, dt=dt, batch=N, on_singular="flag")
        world_seed = seed if isinstance(seed, int) else _deterministic_world(sc)
        current = make_current(sc.current, batch=N, seed=world_seed, dt=dt, common=common_noise or None)
        faults = FaultSchedule(sc.events, n_thrusters=plant.n_thrusters, seed=world_seed,
                               common_noise=common_noise)
        suite = SensorSuite(sc.sensor_profile, batch=N, seed=seed, dt=dt, common_noise=common_noise)
        sensors = suite if faults.empty else FaultySensorSuite(suite, faults)
        w = (plant, current, faults, sensors)
        if len(cache) >= 4:
            cache.pop(next(iter(cache)))
        cache[key] = w
    plant, current, faults, sensors = w
    plant.reset(sc.x0)
    current.reset()
    sensors.reset()
    faults.reset()
    return w


@njit(cache=True)
def _count_bad(x, ok, max_pos, max_speed, max_rate):
    """Members that diverged this period: plant flag, non-finite or implausibly large state."""
    n_bad = 0
    for n in range(x.shape[0]):
        bad = not ok[n]
        for i in range(12):
            v = abs(x[n, i])
            lim = max_pos if i < 3 else (np.inf if i < 6 else (max_speed if i < 9 else max_rate))
            if not (v <= lim) or not np.isfinite(x[n, i]):
                bad = True
        n_bad += bad
    return n_bad


def _bad_rows(x, ok) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        a = np.abs(x)
        return (~ok | ~np.isfinite(x).all(axis=1) | (a[:, :3] > MAX_POSITION).any(axis=1)
                | (a[:, 6:9] > MAX_SPEED).any(axis=1) | (a[:, 9:] > MAX_RATE).any(axis=1))


class Loop:
    """The running state of one `simulate` call: the world, the vehicle's software, the recording, and what
    carries from one control step to the next. `control_step` is the loop's body."""

    def __init__(self, setup: Setup, world, grid: Grid, rec: Recording, scenario: Scenario, one_call_from: float):
        self.plant, self.current, self.faults, self.sensors = world
        self.ctrl, self.kf, self.allocate = setup.ctrl, setup.kf, setup.allocator.allocate
        self.rec, self.reference, self.t_at, self.n_sub = rec, scenario.reference, grid.t, grid.n_sub
        self.one_call_from = one_call_from   # from then on nothing changes inside a period: one kernel call each
        N = self.ctrl.batch
        self.alive = np.ones(N, dtype=bool)
        self.singular = np.zeros(N, dtype=bool)   # the controller's own Euler singularity was reached (PID)
        self.all_alive = True
        self.frozen = None                      # x(t_k) of the members that diverged, held from then on
        self.tau_applied = np.zeros((N, 6))     # the wrench in force since the last command (0 before the first)
        self.x_f_prev = self.kf.x.copy()
        self.thrust_sum = np.zeros((N, self.plant.n_thrusters))
        self.ok_period = np.ones(N, dtype=bool)


def control_step(loop: Loop, k: int) -> None:
    """Control step k of the loop, in the order the ROS graph follows too (module docstring, steps 1-5)."""
    tk = loop.t_at(k)
    x = loop.plant.x
    loop.kf.fuse(tk, loop.sensors.step(tk, x), loop.tau_applied)       # 1-2: instruments due at t_k, the filter
    x_f = _estimate_of_the_living(loop)
    r = loop.reference(tk)
    tau = _command_of_the_living(loop, loop.ctrl.update(x_f, r, loop.tau_applied))   # 3: the controller
    singular = getattr(loop.ctrl, "singular", None)
    if singular is not None:
        loop.singular |= singular
    res = loop.allocate(tau)                                           # 4: allocation
    loop.tau_applied = res.tau_achieved
    x_start = x.copy()        # the plant reuses its state buffers: the recording keeps this copy
    loop.rec.control(k, x_start, x_f, r, loop.ctrl.r_1, tau, res.tau_achieved, res.V, loop.ctrl.diagnostics)
    ok = _advance_plant(loop, k, tk, res.V)                            # 5: the plant over [t_k, t_k + Ts)
    _freeze_diverged(loop, x_start, ok)
    if loop.rec.ok is not None:
        loop.rec.ok[k] = loop.alive


def _estimate_of_the_living(loop: Loop) -> np.ndarray:
    """The filter's estimate, with each diverged member's last estimate held."""
    x_f = loop.kf.x
    if not loop.all_alive:
        x_f = np.where(loop.alive[:, None], x_f, loop.x_f_prev)
    loop.x_f_prev = x_f
    return x_f


def _command_of_the_living(loop: Loop, tau: np.ndarray) -> np.ndarray:
    """tau, with the members that diverged (or whose command is not finite) commanding zero from now on."""
    # vdot is NaN/inf when any entry is (a false alarm on |tau| > 1e154 only costs the exact test): 2x cheaper
    # than isfinite().all() on this once-per-step path
    if not loop.all_alive or not math.isfinite(np.vdot(tau, tau)):
        loop.alive &= np.isfinite(tau).all(axis=1)
        loop.all_alive = bool(loop.alive.all())
        tau = np.where(loop.alive[:, None], tau, 0.0)
    return tau


def _advance_plant(loop: Loop, k: int, tk: float, V: np.ndarray) -> np.ndarray:
    """Step 5: V held over the period; returns which members' plant stayed ok. The instruments due inside the
    period are fused at their own plant step (with the wrench of this command)."""
    plant, rec = loop.plant, loop.rec
    if tk >= loop.one_call_from - 1e-9:
        vc = loop.current.velocity(tk)
        plant.step(V, vc, n=loop.n_sub)
        if rec.current is not None:
            rec.current[k] = vc
        if rec.thrust is not None:
            rec.thrust[k] = plant.thrust
        return plant.ok
    ok, thr = loop.ok_period, loop.thrust_sum
    ok[:] = True
    thr[:] = 0.0
    faults = loop.faults
    for j in range(loop.n_sub):
        t = loop.t_at(k, j)
        if j:
            meas = loop.sensors.step(t, plant.x)
            if meas:
                loop.kf.fuse(t, meas, loop.tau_applied)
        vc = loop.current.velocity(t)
        if faults.empty:
            plant.step(V, vc)
        else:
            vc = faults.current(t, vc)
            plant.step(V, vc, **faults.plant_kwargs(t))
        if j == 0 and rec.current is not None:
            rec.current[k] = vc
        np.logical_and(ok, plant.ok, out=ok)
        if rec.thrust is not None:
            np.add(thr, plant.thrust, out=thr)
    if rec.thrust is not None:
        rec.thrust[k] = thr / loop.n_sub
    return ok


def _freeze_diverged(loop: Loop, x_start: np.ndarray, ok: np.ndarray) -> None:
    """Once per period: a member that went bad is frozen at x(t_k) with its thrusters idle, from then on."""
    plant = loop.plant
    xn = plant.x
    if _count_bad(xn, ok, MAX_POSITION, MAX_SPEED, MAX_RATE) or not loop.all_alive:
        newly = loop.alive & _bad_rows(xn, ok)
        if newly.any():
            loop.frozen = x_start.copy() if loop.frozen is None else np.where(newly[:, None], x_start, loop.frozen)
            loop.alive &= ~newly
            loop.all_alive = False
        plant.hold(~loop.alive, loop.frozen)


def simulate(scenario=None, controller: str = "l1", duration=None, seed=None, batch: int = 1, overrides=None,
             record=True, control_period=None, plant_dt=None, allocation: str = DEFAULT_METHOD,
             failed_thrusters=None, common_noise: bool = True, controller_params="controller.yaml",
             kalman_params="kalman.yaml", setup: Setup | None = None, stability: bool = False, x0=None,
             fast: bool = True) -> dict:
    """Run the closed loop; returns a dict of numpy arrays on the control grid (module docstring for the order).

    scenario: Scenario, file/name (default config/scenario_paper.yaml); controller 'l1' | 'pid';
    duration [s] and seed override the scenario's (seed: an int, or one per member, N ints, with common_noise
    False: member n's sensor noise is then that of a batch of one with seed[n], for scenarios without other random
    streams); batch N vehicles; overrides: controller gains, (6,) or per
    member (N, 6) (`kg`, `gamma` for L1; `P`, `I`, `D`, `N` for the PID) or any flat controller parameter
    (`l1.form`, `lqr.max_state_error`, ...); record: True (every signal), False (only t, ok, singular, x_final, j_ga) or
    an iterable of signal names; allocation 'priority' (attitude first, default) | 'pinv' (the paper's) |
    'bounded'; failed_thrusters: the allocator's failure mask (8,) or (N, 8) (what the allocator knows;
    physical faults come from the scenario's events);
    common_noise: one current / sensor-noise realisation for the whole batch (common random numbers);
    setup: a `build(...)` result to reuse (controller, filter and allocator are reset, not rebuilt);
    stability: add the per-loop stability report (slower: eigenvalue analyses) under 'stability';
    x0: initial state (12,) or per member (N, 12) instead of the scenario's (the filter and the controller's
    reference attenuator start there too);
    fast: when nothing can change between control steps (a constant current, or a ramp's after its end; no fault
    events; every sensor due only on the control grid without delay) advance the plant a whole period in one
    kernel call (the same results to round-off, far less Python overhead); False steps it one plant step at a
    time as in step 5.

    Signals (N = batch, K = control steps): t (K,); eta_true, nu_true, reference, r_1, tau, tau_achieved
    (N, K, 6); x_filtered (N, K, 12); V, thrust (N, K, 8); current (N, K, 3); ok_t (N, K); ok, j_ga (N,);
    singular (N,) (the controller reached its own Euler singularity, PID only); x_final (N, 12); L1: tau_lqr, tau_adaptive, sigma_hat, r_ffp; PID: tau_p, tau_i, tau_d (N, K, 6);
    meta dict (controller, Ts, plant_dt, seed, duration, batch, allocation, wall_time_s).
    """
    if setup is None:
        setup = build(scenario, controller, batch, overrides, control_period, plant_dt, controller_params,
                      kalman_params, allocation, failed_thrusters)
    elif overrides:
        raise ValueError("pass overrides to build(), not together with a prebuilt setup")
    elif batch != 1 and batch != setup.ctrl.batch:
        raise ValueError(f"batch {batch} does not match the setup's batch {setup.ctrl.batch}")
    loop, seed, duration = _start(setup, duration, seed, x0, record, common_noise, fast)
    wall0 = time.perf_counter()
    for k in range(loop.rec.j_r1.shape[0]):
        control_step(loop, k)
    wall = time.perf_counter() - wall0
    out = _outputs(loop, setup)
    out["meta"] = {"controller": setup.controller_type, "Ts": setup.Ts, "plant_dt": setup.dt,
                   "seed": seed if isinstance(seed, int) else list(seed),
                   "duration": duration, "batch": setup.ctrl.batch, "allocation": setup.allocator.method,
                   "scenario": setup.scenario.name, "common_noise": bool(common_noise), "wall_time_s": wall}
    if stability:
        out["stability"] = stability_report(setup)
    return out


def _start(setup: Setup, duration, seed, x0, record, common_noise, fast):
    """The world reset to the scenario's start (or x0), the software reset, an empty recording: the Loop."""
    sc, N = setup.scenario, setup.ctrl.batch
    duration = float(sc.duration if duration is None else duration)
    grid = Grid(setup.Ts, setup.dt, setup.n_sub, control_steps(duration, setup.Ts))
    seed = member_seeds(sc.seed if seed is None else seed, N, bool(common_noise))
    world = _world(setup, N, seed, bool(common_noise))
    plant, current, faults, sensors = world
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape not in ((12,), (N, 12)) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be finite with shape (12,) or ({N}, 12), got {x0.shape}")
        plant.reset(x0)
    start = sc.x0 if x0 is None else x0
    setup.ctrl.reset(N, r0=start[..., :6])   # the reference filter starts at the initial pose: no step from the origin
    setup.kf.reset(N, x0=start)
    names = selected(record, setup.controller_type)
    rec = Recording(names, setup.controller_type, grid.K, N, plant.n_thrusters)
    if not fast:
        one_call_from = math.inf
    elif grid.n_sub == 1:       # one plant step per period (the PID's 5 ms): nothing happens inside a period
        one_call_from = 0.0 if faults.empty else math.inf
    else:
        one_call_from = _constant_between_control_steps(current, faults, sensors, grid.n_sub, grid.dt)
    return Loop(setup, world, grid, rec, sc, one_call_from), seed, duration


def _outputs(loop: Loop, setup: Setup) -> dict:
    from rov_dp.analysis.metrics import j_ga
    K, N = loop.rec.j_r1.shape[:2]
    t_grid = setup.Ts * np.arange(K)
    out = {"t": t_grid, "ok": loop.alive.copy(), "singular": loop.singular.copy(), "x_final": loop.plant.x.copy()}
    loop.rec.finish()
    jg = j_ga(t_grid, np.swapaxes(loop.rec.j_r1, 0, 1), np.swapaxes(loop.rec.j_yf, 0, 1)) if K > 1 else np.zeros(N)
    out["j_ga"] = np.where(np.isfinite(jg), jg, np.inf)
    out.update(loop.rec.batch_first())
    return out


def summary(signals: dict, member: int = 0) -> dict:
    """rov_dp.analysis.metrics.summarize of one member of a recorded run (the issue's JSON dict)."""
    from rov_dp.analysis.metrics import summarize
    need = ("eta_true", "reference", "tau", "V", "x_filtered", "r_1")
    missing = [n for n in need if n not in signals]
    if missing:
        raise ValueError(f"summary: the run did not record {missing} (simulate(record=True))")
    m = int(member)
    meta = signals.get("meta", {})
    seed = meta.get("seed")
    return summarize(signals["t"], signals["eta_true"][m], signals["reference"][m], signals["tau"][m],
                     signals["V"][m], eta_filtered=signals["x_filtered"][m, :, :6], r_1=signals["r_1"][m],
                     controller=meta.get("controller"), seed=seed[m] if isinstance(seed, list) else seed,
                     ok=bool(signals["ok"][m]) and not bool(signals.get("singular", np.zeros(m + 1, bool))[m]))
