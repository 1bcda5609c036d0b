"""The LQR's lead (controllers/mcpilco/deployment/lead.py, deploy.yml ``lqr_lead``): the prediction's arithmetic on hand-made
motions, its row memory, that it compensates a measurement delay on a smooth motion, the deployment with and
without it, and its input checks. The fused deployment against the composed one with the lead:
tests/test_mcpilco_fused.py."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from controllers.mcpilco.deployment import deploy
from controllers.mcpilco.deployment.lead import LeadLQR, LeadState, lead_states
from controllers.registry import controller_config
from simulator.common import HarnessError
from simulator.stage import load_stage

H = 0.002


def test_constant_acceleration_is_predicted_exactly():
    """q = q0 + v0 t + a t^2 / 2 with exact velocities: from the second call on, the state L ahead (to rounding);
    the first call has no previous velocity and leads by L v only."""
    q0, v0, acc, L = np.array([0.3, -0.2]), np.array([1.5, -0.7]), np.array([-4.0, 2.5]), 0.012

    def state(t):
        return np.concatenate([q0 + v0 * t + 0.5 * acc * t * t, v0 + acc * t])[None, :]

    st = LeadState(1)
    first = lead_states(0.0, state(0.0), np.array([True]), L, st)
    np.testing.assert_allclose(first[0], np.concatenate([q0 + L * v0, v0]), rtol=0, atol=1e-15)
    for k in range(1, 6):
        out = lead_states(k * H, state(k * H), np.array([True]), L, st)
        np.testing.assert_allclose(out[0], state(k * H + L)[0], rtol=0, atol=1e-12)


def test_rows_off_the_lqr_see_the_state_and_restart_their_memory():
    st = LeadState(3)
    X0 = np.array([[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 3.0, 3.0]])
    X1 = X0 + np.array([0.0, 0.0, 0.1, 0.2])
    lead_states(0.0, X0, np.array([True, True, False]), 0.01, st)
    out = lead_states(H, X1, np.array([True, False, True]), 0.01, st)
    assert np.array_equal(out[1], X1[1])  # off the LQR: as measured
    a0 = (X1[0, 2:] - X0[0, 2:]) / H  # on it twice in a row: the velocity difference
    np.testing.assert_allclose(out[0, 2:], X1[0, 2:] + 0.01 * a0, rtol=1e-15)
    np.testing.assert_allclose(out[2, 2:], X1[2, 2:])  # just (re)entered: a = 0
    assert list(st.has_prev) == [True, False, True]
    # no time step (the same t again, or a first call): a = 0 on every row
    again = lead_states(H, X1, np.ones(3, dtype=bool), 0.01, st)
    np.testing.assert_allclose(again[:, 2:], X1[:, 2:])


def test_lead_compensates_a_measurement_delay_on_a_smooth_motion():
    """Fed states 12 ms old of a swinging motion, the 12 ms lead lands within a few percent of the true state's
    distance from the stale one."""
    L = 0.012
    d = round(L / H)
    t = np.arange(400) * H
    w = np.array([3.0, 5.0])
    q = np.sin(np.outer(t, w))
    v = np.cos(np.outer(t, w)) * w
    X = np.concatenate([q, v], axis=1)
    st = LeadState(1)
    err_lead, err_stale = [], []
    for k in range(d, len(t)):
        out = lead_states(t[k], X[k - d][None, :], np.array([True]), L, st)[0]
        err_lead.append(np.abs(out - X[k]).max())
        err_stale.append(np.abs(X[k - d] - X[k]).max())
    assert max(err_lead[1:]) < 0.05 * max(err_stale)


def test_deployment_with_and_without_the_lead():
    """lqr_lead null is the deployment without the option (no wrapper); a lead wraps only the LQR: the switch level
    and the LQR's gain are the same, and the torques near the top differ."""
    stage = load_stage("v2")
    params = stage.robot_parameters("pendubot")
    cfg = controller_config("mcpilco", "pendubot")
    plain = deploy.build("pendubot", params, {**cfg, "lqr_lead": None})
    led = deploy.build("pendubot", params, {**cfg, "lqr_lead": 0.01})
    assert getattr(plain.inner, "_lead", None) is None and led.inner._lead == 0.01
    assert plain.inner.rho == led.inner.rho and np.array_equal(plain.inner._K, led.inner._K)
    X = np.array([[np.pi + 0.02, -0.01, 0.3, -0.2], [np.pi - 0.03, 0.02, -0.5, 0.4]])
    outs = []
    for ctrl in (plain, led):
        ctrl.reset_batch(2)
        for k in range(30):  # past the rate limit's first 10 LQR steps
            u = ctrl.get_control_batch(k * H, X + 1e-4 * k * np.array([1.0, -1.0, 3.0, -2.0]))
        outs.append(u)
    assert not np.array_equal(outs[0], outs[1])
    composed = deploy.build_composed("pendubot", params, {**cfg, "lqr_lead": 0.01})
    assert isinstance(composed.inner.inner.second, LeadLQR)


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan")])
def test_bad_lead_is_a_one_line_error(bad):
    stage = load_stage("v2")
    params = stage.robot_parameters("acrobot")
    with pytest.raises(HarnessError, match="lqr_lead"):
        deploy.build("acrobot", params, {**controller_config("mcpilco", "acrobot"), "lqr_lead": bad})
    with pytest.raises(ValueError, match="lead"):
        LeadLQR(deploy.build("acrobot", params, controller_config("mcpilco", "acrobot")), bad)


def test_cli_bad_lead_exits_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "scoring.run", "--controller", "mcpilco", "--robot", "acrobot",
                        "--set", "lqr_lead=-1", "--criteria", "performance", "--no-plots", "--out", str(tmp_path)],
                       check=False, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "lqr_lead" in r.stderr and "Traceback" not in r.stderr
    from controllers.mcpilco.learning import validate

    assert validate.main(["--robot", "acrobot", "--lqr-leads", "0"]) == 2
