"""Thruster geometry, static map and dynamics against von Benzon et al. 2022 (issue 2)."""
import numpy as np
import pytest
from scipy import signal

from rov_sim.thrusters import (ThrusterDynamics, canonical_realisation, command_from_thrust, configuration_matrix,
                               max_thrust, thrust_from_command)


@pytest.fixture(scope="module")
def T(params):
    return configuration_matrix(params.thruster_positions, params.thruster_directions)


def test_configuration_matrix_rank_and_pseudo_inverse(T):
    assert T.shape == (6, 8)
    assert np.linalg.matrix_rank(T) == 6
    np.testing.assert_allclose(T @ np.linalg.pinv(T), np.eye(6), atol=1e-12)


def test_columns_are_r_cross_e_by_hand(T):
    # thruster 1: r = (0.156, 0.111, 0.085), e = (0.7071, -0.7071, 0)
    # r x e = (ry*ez - rz*ey, rz*ex - rx*ez, rx*ey - ry*ex)
    np.testing.assert_allclose(T[:, 0], [0.7071, -0.7071, 0,
                                         0.111 * 0 - 0.085 * -0.7071,
                                         0.085 * 0.7071 - 0.156 * 0,
                                         0.156 * -0.7071 - 0.111 * 0.7071], atol=1e-12)
    # thruster 8: r = (-0.120, -0.218, 0), e = (0, 0, -1)
    np.testing.assert_allclose(T[:, 7], [0, 0, -1, -0.218 * -1 - 0, 0 - (-0.120) * -1, 0], atol=1e-12)


def test_static_map(params):
    c = params.static_thrust_coefficients
    assert max_thrust(c) == pytest.approx(30.4, abs=0.05)
    V = np.linspace(-0.97, 0.97, 20001)
    assert np.all(np.diff(thrust_from_command(V, c)) > 0)
    np.testing.assert_allclose(command_from_thrust(thrust_from_command(V, c), c), V, atol=1e-9)
    # saturation: commands beyond +-1 act as +-1, requests beyond the peak ask for the full command
    assert thrust_from_command(1.7, c) == pytest.approx(thrust_from_command(1.0, c))
    assert command_from_thrust(-100.0, c) == -1.0 and command_from_thrust(100.0, c) == 1.0
    # batch shape preserved
    assert command_from_thrust(np.zeros((4, 8)), c).shape == (4, 8)


def test_dynamics_dc_gain_rise_and_settling(params):
    dt = 0.001
    dyn = ThrusterDynamics(params.thruster_num, params.thruster_den, dt)
    assert dyn.dc_gain == pytest.approx(1.0, abs=1e-12)
    z = dyn.initial_state((), 1)
    y = []
    for _ in range(1000):
        z, f = dyn.step(z, np.ones(1))
        y.append(f[0])
    t = (np.arange(1000) + 0.5) * dt  # mean over each step sits at mid-step
    y = np.array(y)
    t63 = t[np.argmax(y >= 0.632)]
    outside = np.flatnonzero(np.abs(y - 1.0) > 0.02)
    t_settle = t[outside[-1] + 1]
    assert t63 == pytest.approx(0.020, abs=0.005)
    assert t_settle == pytest.approx(0.2, abs=0.06)
    # exact discretisation: matches scipy's continuous step response at the step ends
    _, ys = signal.step((params.thruster_num, params.thruster_den), T=np.arange(0, 1001) * dt)
    ys = ys[1:]
    z = dyn.initial_state((), 1)
    ends = []
    for _ in range(1000):
        z, _ = dyn.step(z, np.ones(1))
        ends.append((dyn.C @ z[0].T)[0])
    np.testing.assert_allclose(ends, ys, atol=1e-6)


def test_canonical_realisation_is_the_transfer_function(params):
    num, den = params.thruster_num, params.thruster_den
    A, B, C = canonical_realisation(num, den)
    for s in (0.0, 1.0, 30j, 5.0 + 200j):
        K = (C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B))[0, 0]
        assert K == pytest.approx(np.polyval(num, s) / np.polyval(den, s), rel=1e-12)
