"""The self-balancing MC-PILCO policy (trained_policies/<robot>/selfbalance/): the training command's --horizon
option, and the shipped policy run alone (no LQR, no recovery policy) on the nominal v2 plant for 10 s."""

from __future__ import annotations

import pytest

from controllers.mcpilco import train


class _Stop(Exception):
    pass


def _config_of(argv, monkeypatch, tmp_path):
    """The LoopConfig ``train.main(argv)`` would train with (``learn`` replaced by a recorder that stops the run)."""
    seen = {}

    def fake_learn(cfg, seed, log=print, progress=None):
        seen["cfg"] = cfg
        raise _Stop

    monkeypatch.setattr(train, "learn", fake_learn)
    with pytest.raises(_Stop):
        train.main([*argv, "--out", str(tmp_path / "out"), "--init", "none"])
    return seen["cfg"]


def test_horizon_option_sets_only_the_particle_horizon(monkeypatch, tmp_path):
    base = _config_of(["--robot", "pendubot"], monkeypatch, tmp_path)
    cfg = _config_of(["--robot", "pendubot", "--horizon", "150"], monkeypatch, tmp_path)
    assert base.opt.horizon == train.settings("robust", "pendubot").opt.horizon == 100
    assert cfg.opt.horizon == 150 and cfg.to_dict()["opt"]["horizon"] == 150  # to_dict is what the json records
    a, b = base.to_dict(), cfg.to_dict()
    a["opt"].pop("horizon"), b["opt"].pop("horizon")
    assert a == b


@pytest.mark.parametrize("extra", [["--horizon", "1"], ["--horizon", "x"], ["--variant", "report", "--horizon", "150"],
                                   ["--stage", "v3", "--horizon", "150"]])
def test_horizon_option_rejects_bad_values_with_status_2(extra, capsys):
    with pytest.raises(SystemExit) as err:
        train.main(["--robot", "pendubot", *extra])
    assert err.value.code == 2
    assert "--horizon" in capsys.readouterr().err.strip().splitlines()[-1]


SHIPPED = ["pendubot"]  # robots with a trained_policies/<robot>/selfbalance/ policy


@pytest.mark.parametrize("robot", SHIPPED)
def test_shipped_selfbalance_policy_alone_ends_in_the_success_box(robot):
    """The shipped policy alone (no LQR, no recovery policy, no rate limit) on the nominal v2 plant, 10 s, through
    the deployment's own controller: it swings up and is still inside the success box at the end."""
    import numpy as np

    from controllers.mcpilco import deploy
    from controllers.mcpilco.io import load_policy
    from scoring.robustness import final_state_success
    from simulator import plant
    from simulator.simulate import SimConfig, simulate
    from simulator.stage import load_stage

    path = deploy.POLICY_DIR / robot / "selfbalance" / "policy.npz"
    _, meta = load_policy(path)  # shipped: a missing file fails here
    assert meta["robot"] == robot and meta["config"]["opt"]["horizon"] == 150
    assert meta["interaction_s"] <= 60.0 and meta["commit"] and isinstance(meta["seed"], int)
    stage = load_stage("v2")
    params = stage.robot_parameters(robot)
    ctrl = deploy.build(robot, params, {"policy": str(path), "use_lqr": False})
    tr = simulate(ctrl, params, config=SimConfig.from_stage(stage))
    assert tr.T[-1] == pytest.approx(10.0)
    assert np.abs(tr.U).max() <= meta["u_max"] + 1e-9
    h = plant.end_effector_height(tr.X, params)
    assert (h[tr.T >= 5.0] > 0.45).all()  # up for the whole second half, not passing through at the end
    assert final_state_success(tr.X[-1:], stage.goal, stage.robustness["success_epsilon"])[0]
