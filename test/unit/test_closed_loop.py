"""Offline closed loop (rov_dp/simulation/closed_loop.py): order of operations, determinism, batching, divergence, and the
paper's L1-vs-PID comparison on the default scenario as a regression test."""
import dataclasses

import numpy as np
import pytest

from rov_dp.simulation.closed_loop import build, simulate, stability_report, summary
from rov_dp.control.l1 import dc_gain
from rov_dp.parameters import load_ros_params
from rov_dp.control.pid import TABLE2, pole_radius
from rov_sim.plant import Plant
from rov_sim.thrusters import thrust_from_command


@pytest.fixture(scope="module")
def l1_setup():
    return build(controller="l1")


# --- semantics -----------------------------------------------------------------------------------------------
def test_order_of_operations_matches_a_reference_loop(l1_setup):
    """simulate() = the documented steps 1-5, written out here with the components themselves (the filter fed
    each plant step's measurements, read at control steps, as the ROS filter node does). K spans more than one
    of the recording's chunks (rov_dp.simulation.recording._CHUNK: arrays held by reference, then copied)."""
    K = 70
    sig = simulate(setup=l1_setup, duration=K * 0.1)
    st = build(controller="l1")
    sc, ctrl, kf, alloc = st.scenario, st.ctrl, st.kf, st.allocator
    plant = Plant(st.vehicle, dt=st.dt, batch=1, on_singular="flag")
    plant.reset(sc.x0)
    current = sc.make_current(1)
    suite = sc.make_sensors(1)
    ctrl.reset(1)
    kf.reset(1, x0=sc.x0)
    tau_ach = np.zeros((1, 6))
    for k in range(K):
        tk = k * st.Ts
        for j in range(st.n_sub):
            t = tk + j * st.dt
            meas = suite.step(t, plant.x)
            if meas or j == 0:
                kf.fuse(t, meas, tau_ach)   # each at its acquisition time (test_kalman_delayed: = a plain filter)
            if j == 0:
                np.testing.assert_allclose(sig["eta_true"][0, k], plant.x[0, :6], atol=1e-9)
                np.testing.assert_allclose(sig["nu_true"][0, k], plant.x[0, 6:], atol=1e-9)
                np.testing.assert_allclose(sig["x_filtered"][0, k], kf.x[0], atol=1e-9)
                np.testing.assert_allclose(sig["reference"][0, k], sc.reference(tk), atol=0)
                tau = ctrl.update(kf.x, sc.reference(tk), tau_ach)
                res = alloc.allocate(tau)
                np.testing.assert_allclose(sig["r_1"][0, k], ctrl.r_1[0], atol=1e-9)
                np.testing.assert_allclose(sig["tau_lqr"][0, k], ctrl.diagnostics["lqr"][0], atol=1e-7)
                np.testing.assert_allclose(sig["tau"][0, k], tau[0], atol=1e-7)
                np.testing.assert_allclose(sig["V"][0, k], res.V[0], atol=1e-9)
                np.testing.assert_allclose(sig["tau_achieved"][0, k], res.tau_achieved[0], atol=1e-7)
                V, tau_ach = res.V, res.tau_achieved
            plant.step(V, current.velocity(t))
    assert sig["t"].shape == (K,) and sig["eta_true"].shape == (1, K, 6)


def test_deterministic_and_seeded(l1_setup):
    a = simulate(setup=l1_setup, duration=3.0, seed=4)
    b = simulate(setup=l1_setup, duration=3.0, seed=4)
    c = simulate(setup=l1_setup, duration=3.0, seed=5)
    for name in ("eta_true", "x_filtered", "tau", "V", "thrust", "r_1"):
        np.testing.assert_array_equal(a[name], b[name])
    assert np.abs(a["x_filtered"] - c["x_filtered"]).max() > 1e-4      # other noise realisation


def test_batch_with_common_random_numbers_and_per_member_gains(l1_setup):
    one = simulate(setup=l1_setup, duration=10.0)
    kg = np.tile(l1_setup.ctrl.kg[0], (3, 1))
    kg[1, 0] *= 1.2                                       # member 1 asks for 20 % more in x
    batch = simulate(controller="l1", batch=3, duration=10.0, overrides={"kg": kg})
    for name in ("eta_true", "x_filtered", "tau", "V"):
        np.testing.assert_allclose(batch[name][0], one[name][0], atol=1e-9)
        np.testing.assert_allclose(batch[name][2], one[name][0], atol=1e-9)
    # cancel form at steady state (the shaped 1 m reference has arrived after ~6 s): eta_x = G0 Kg r with
    # Kg = 1 / G0, so +20 % Kg_x moves x up by 0.2 r (r = 1 m)
    dx = batch["eta_true"][1, -10:, 0].mean() - batch["eta_true"][0, -10:, 0].mean()
    assert dx == pytest.approx(0.2, abs=0.02)
    # z has its own Kg: same steady state (the transients couple through saturation and the pitch moment of the
    # horizontal thrusters)
    assert batch["eta_true"][1, -10:, 2].mean() == pytest.approx(batch["eta_true"][0, -10:, 2].mean(), abs=5e-3)
    with pytest.raises(ValueError, match="rows"):
        simulate(controller="l1", batch=2, duration=1.0, overrides={"kg": kg})


def test_divergent_member_is_frozen_and_flagged(l1_setup):
    """Member 0 starts rolling at 100 rad/s (twice the plausible limit; the fixed-step RK4 is unstable on its
    quadratic roll damping there, and the plant flags the overflow): flagged at once, frozen, its outputs
    finite; member 1 is unaffected and equals a single run."""
    x0 = np.zeros((2, 12))
    x0[0, 9] = 100.0
    sig = simulate(controller="l1", batch=2, duration=3.0, x0=x0)
    assert sig["ok"].tolist() == [False, True]
    assert not sig["ok_t"][0].any() and sig["ok_t"][1].all()
    for name, arr in sig.items():
        if isinstance(arr, np.ndarray) and arr.dtype.kind == "f":
            assert np.isfinite(arr).all(), name
    np.testing.assert_allclose(sig["eta_true"][0], np.broadcast_to(x0[0, :6], (30, 6)))
    assert np.all(sig["V"][0, 1:] == 0.0)
    one = simulate(setup=l1_setup, duration=3.0)
    np.testing.assert_allclose(sig["eta_true"][1], one["eta_true"][0], atol=1e-9)


def test_record_false_and_j_ga(l1_setup):
    from rov_dp.analysis.metrics import j_ga
    full = simulate(setup=l1_setup, duration=5.0)
    lean = simulate(setup=l1_setup, duration=5.0, record=False)
    assert set(lean) == {"t", "ok", "singular", "x_final", "j_ga", "meta"}
    np.testing.assert_allclose(lean["x_final"], full["x_final"])
    ref = j_ga(full["t"], full["r_1"][0], full["x_filtered"][0, :, :6])
    assert lean["j_ga"][0] == pytest.approx(ref, rel=1e-12) and ref > 0
    some = simulate(setup=l1_setup, duration=2.0, record=["V", "tau"])
    assert {"V", "tau"} <= set(some) and "eta_true" not in some
    with pytest.raises(ValueError, match="unknown signal"):
        simulate(setup=l1_setup, duration=1.0, record=["nope"])


def test_thrust_is_the_lagged_force_and_current_recorded(l1_setup):
    sig = simulate(setup=l1_setup, duration=3.0)
    # the thrusters lag the static F(V): at the first step each one's mean force is far below its command's
    static = thrust_from_command(sig["V"][0, 0], l1_setup.allocator.coeffs)
    assert np.abs(static).max() > 0.5
    assert np.all(np.abs(sig["thrust"][0, 0]) < 0.85 * np.abs(static) + 1e-9)
    np.testing.assert_allclose(sig["current"][0], np.broadcast_to([0.21, 0.21, 0.05], (30, 3)))


def test_pid_period_plant_step_and_stability_report():
    st = build(controller="pid")
    assert st.Ts == 0.005 and st.dt == 0.005 and st.n_sub == 1      # config/controller.yaml pid.control_period
    rep = stability_report(st)
    rho = pole_radius(*(np.array(TABLE2[k]) for k in "PIDN"), 0.005)
    assert [rep["loops"][d]["pole_radius"] for d in ("x", "y", "z", "roll", "pitch", "yaw")] == \
        pytest.approx(rho.tolist())
    assert [rep["loops"][d]["stable"] for d in ("x", "y", "roll")] == [False, False, True]
    st01 = build(controller="pid", control_period=0.1)
    assert st01.dt == 0.01 and not stability_report(st01)["loops"]["roll"]["stable"]


def test_l1_stability_report(l1_setup):
    rep = stability_report(l1_setup)
    assert rep["stable"] and all(v["stable"] for v in rep["loops"].values())
    assert rep["lqr_full_with_thrusters"] == pytest.approx(max(v["pole_radius"] for v in rep["loops"].values()),
                                                           abs=1e-6)   # decoupled per DOF at rest
    assert 0 < rep["adaptation_loop"] < 1


def test_thruster_failure_event_removes_its_force():
    from rov_sim.scenario import load_scenario
    sc = load_scenario()
    sc = dataclasses.replace(sc, events=({"t": 1.0, "type": "thruster_failure", "thruster": 2},))
    sig = simulate(sc, controller="l1", duration=3.0)
    t = sig["t"]
    assert np.abs(sig["thrust"][0, t >= 1.5, 1]).max() < 0.05          # decays with the thruster lag
    assert np.abs(sig["thrust"][0, (t > 0.2) & (t < 1.0), 1]).max() > 1.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="controller"):
        build(controller="lqr")
    with pytest.raises(ValueError, match="duration"):
        simulate(controller="l1", duration=0.05)
    with pytest.raises(ValueError, match="multiple"):
        build(controller="l1", plant_dt=0.03)
    with pytest.raises(ValueError, match="x0"):
        simulate(controller="l1", duration=1.0, x0=np.zeros(11))


# --- the paper's comparison (default scenario, seed 0, Kg = documented DC-gain inverse) ------------------------------
@pytest.fixture(scope="module")
def paper():
    faithful = load_ros_params("controller_paper.yaml", node="controller")
    out = {}
    for name, kw in (("l1", {}), ("pid", {"controller": "pid"}),
                     ("faithful", {"overrides": faithful, "allocation": "pinv"})):
        sig = simulate(**{"controller": "l1", **kw})
        out[name] = (sig, summary(sig))
    return out


XYZ = ("x", "y", "z")


def _sat(summ):
    s = np.asarray(summ["thrusters"]["saturation_time_s"])
    return int((s > 0).sum()), float(s.sum())


def test_paper_comparison_reproduced_claims(paper):
    """The paper's claims with the shipped default L1 (cancel form, shaped reference, priority allocation, untuned).

    Measured (seed 0): overshoot L1 0.63 / 0.71 / 0.62 %, PID 0.85 / 1.62 / 1.24 % (x / y / z, the PID on the same
    shaped reference); steady-state error L1 0.07 / 0.16 / 0.20 cm; ITAE L1 7.0 / 7.9 / 9.8, PID 8.9 / 27.5 /
    10.4; total variation of the eight commands L1 ~282, PID ~4840; saturation L1 none, PID 3.1 s in all."""
    (l1, s1), (pid, sp) = paper["l1"], paper["pid"]
    assert l1["ok"].all() and pid["ok"].all()
    d1, dp = s1["dof"], sp["dof"]
    for a in XYZ:
        assert d1[a]["overshoot_pct"] <= 2.0 and d1[a]["steady_state_error"] <= 0.01
        assert d1[a]["itae"] < dp[a]["itae"]
    for a in ("roll", "pitch", "yaw"):
        assert d1[a]["steady_state_error"] <= 0.02
    tv1 = np.asarray(s1["thrusters"]["total_variation"])
    tvp = np.asarray(sp["thrusters"]["total_variation"])
    assert tv1.sum() < tvp.sum() and np.all(tv1 < tvp)
    n1, t1 = _sat(s1)
    n_p, t_p = _sat(sp)
    assert n1 < n_p and t1 < t_p


def test_paper_faithful_l1_xy_offset_is_the_algebraic_half_cancellation(paper, l1_setup):
    """The paper-faithful L1 (config/controller_paper.yaml: algebraic form, Eq. 6 alone, pinv) does NOT meet the
    paper's x/y claims with the documented starting Kg: overshoot 2.62 / 2.82 %, sse 2.15 / 2.25 cm, ITAE 39.3 /
    42.2. Reason (docs/design.md §5): the `algebraic` form leaves a steady offset G0 sigma / 2 from the
    current's drag sigma, which the GA-tuned Kg must absorb for one current. Asserted: the offset is that
    prediction; the shipped default (cancel form) has none."""
    s1 = paper["faithful"][1]["dof"]
    vp = l1_setup.vehicle
    v_c = np.array([0.21, 0.21, 0.05])                   # the scenario's current; the vehicle holds at rest
    sigma = (vp.linear_damping[:3] + vp.quadratic_damping[:3] * np.abs(v_c)) * v_c   # drag at nu_r = -v_c
    G0 = np.diag(dc_gain(l1_setup.ctrl.A_m, l1_setup.ctrl.B_m))[:3]
    predicted = G0 * sigma / 2.0                          # 2.16, 2.33, 0.34 cm
    measured = np.array([s1[a]["steady_state_error"] for a in XYZ])
    np.testing.assert_allclose(measured[:2], predicted[:2], rtol=0.10)
    np.testing.assert_allclose(measured[2], predicted[2], rtol=0.25)
    shipped = paper["l1"][1]["dof"]
    assert all(shipped[a]["steady_state_error"] < 0.1 * predicted[i] for i, a in enumerate(XYZ[:2]))


def test_one_kernel_call_per_period_is_identical(l1_setup):
    a = simulate(setup=l1_setup, duration=3.0)
    b = simulate(setup=l1_setup, duration=3.0, fast=False)
    # the n-step plant call solves the thrusters' held-input recursion in closed form: equal to round-off
    for name in ("eta_true", "x_filtered", "tau", "V", "current"):
        np.testing.assert_allclose(a[name], b[name], rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(a["thrust"], b["thrust"], atol=1e-12)


def test_per_member_ramped_current_one_batch_equals_single_runs(l1_setup):
    """A capability sweep runs every current direction in one batch: member n sees its own ramped current, the
    same run as a batch of one with that current; the whole-period plant steps after the ramp's end change
    nothing but round-off."""
    rows = [[0.3, 0.0, 0.0], [0.0, -0.25, 0.05]]
    ramp = {"type": "ramp", "v_ned": rows, "ramp_time": 1.0}
    both = dataclasses.replace(l1_setup.scenario, current=ramp)
    a = simulate(both, batch=2, duration=2.0)
    slow = simulate(both, batch=2, duration=2.0, fast=False)
    np.testing.assert_allclose(a["eta_true"], slow["eta_true"], rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(a["current"][:, -1], rows)
    np.testing.assert_allclose(a["current"][:, 5], 0.5 * np.asarray(rows))   # t = 0.5 s: half way up
    one = simulate(dataclasses.replace(both, current={**ramp, "v_ned": rows[1]}), duration=2.0)
    np.testing.assert_allclose(a["eta_true"][1], one["eta_true"][0], rtol=1e-9, atol=1e-12)


def test_cli_simulate(capsys):
    import json
    from rov_dp.cli import main
    assert main(["simulate", "--controller", "l1", "--duration", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"dof", "thrusters", "effort", "j_ga", "controller", "seed"}
    assert out["controller"] == "l1" and len(out["thrusters"]["saturation_time_s"]) == 8
    assert main(["simulate", "--duration", "1"]) == 0
    text = capsys.readouterr().out
    assert "max|z|" in text and "adaptation loop" in text
    assert main(["simulate", "--scenario", "no_such_scenario.yaml"]) == 1
    assert "no such file" in capsys.readouterr().err
    assert main(["frobnicate"]) == 2
    assert main(["simulate", "--controller", "lqr"]) == 2


# --- the time grid (rov_sim.time_grid), shared with the nodes ------------------------------------------------------
def test_time_grid_rules_and_the_nodes_grid():
    from rov_dp.ros import node as nc
    from rov_sim.time_grid import Grid, make_grid
    from rov_sim.scenario import load_scenario
    sc = load_scenario("scenario_paper.yaml")
    g = make_grid(0.1, 0.01, 60.0)
    assert g == Grid(0.1, 0.1 / 10, 10, 600)
    assert make_grid(0.005, 0.01) == Grid(0.005, 0.005, 1, 0)          # Ts not a multiple of dt: dt = Ts
    assert make_grid(0.1, 0.01, plant_dt=0.02).n_sub == 5
    with pytest.raises(ValueError, match="integer multiple"):
        make_grid(0.1, 0.01, plant_dt=0.03)
    with pytest.raises(ValueError, match="positive integer number of control periods"):
        make_grid(0.1, 0.01, 60.05)
    # the frame time: k Ts + j dt in that order (the offline loop's t_k + j dt), not (k n_sub + j) dt
    for k, j in ((0, 0), (3, 7), (599, 9), (123, 0)):
        assert g.t(k, j) == (k * 0.1) + j * (0.1 / 10)
    assert g.t(3, 7) != (3 * 10 + 7) * g.dt                             # the two differ in the last bit here
    assert nc.grid(sc) == make_grid(sc.control_period, sc.dt, sc.duration)
    assert nc.grid(sc, 0.005, -1.0) == Grid(0.005, 0.005, 1, 0)
    with pytest.raises(nc.StartupError, match="control periods"):
        nc.grid(sc, 0.1, 0.25)


def test_sensors_on_control_grid():
    from rov_sim.time_grid import sensors_on_control_grid
    from rov_sim.sensors import load_profile
    assert sensors_on_control_grid(load_profile("default"), 10, 0.01)
    assert not sensors_on_control_grid(load_profile("realistic"), 10, 0.01)
    assert not sensors_on_control_grid({"a": {"rate": 20.0, "delay": 0.0}}, 10, 0.01)   # samples between steps
    assert sensors_on_control_grid({"a": {"rate": 5.0, "delay": 0.2}}, 10, 0.01)      # delay of whole periods
    assert not sensors_on_control_grid({"a": {"rate": 5.0, "delay": 0.05}}, 10, 0.01)


def test_the_offline_loop_and_the_nodes_share_the_grid(l1_setup):
    from rov_dp.ros import node as nc
    for setup in (l1_setup, build(controller="pid")):
        g = nc.grid(setup.scenario, setup.Ts)
        assert (g.Ts, g.dt, g.n_sub) == (setup.Ts, setup.dt, setup.n_sub)
