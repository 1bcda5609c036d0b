"""The training command's --horizon and --u-max options (the self-balancing runs' particle horizon,
docs/notebook/mcpilco/training.md): each replaces its recipe key alone, and bad values exit 2."""

from __future__ import annotations

import pytest

from controllers.mcpilco import train
from controllers.mcpilco.learning.settings import recipe


class _Stop(Exception):
    pass


def _config_of(argv, monkeypatch, tmp_path):
    """The recipe ``train.main(argv)`` would train with (``learn`` replaced by a recorder that stops the run)."""
    seen = {}

    def fake_learn(cfg, seed, *args, **kwargs):
        seen["cfg"] = cfg
        raise _Stop

    monkeypatch.setattr(train, "learn", fake_learn)
    with pytest.raises(_Stop):
        train.main([*argv, "--out", str(tmp_path / "out"), "--init", "none"])
    return seen["cfg"]


def test_horizon_option_sets_only_the_particle_horizon(monkeypatch, tmp_path, torch_globals):
    base = _config_of(["--robot", "pendubot"], monkeypatch, tmp_path)
    cfg = _config_of(["--robot", "pendubot", "--horizon", "150"], monkeypatch, tmp_path)
    assert base.opt.horizon == recipe("robust", "pendubot").opt.horizon == 100
    assert cfg.opt.horizon == 150 and cfg.to_dict()["opt"]["horizon"] == 150  # to_dict is what the json records
    a, b = base.to_dict(), cfg.to_dict()
    a["opt"].pop("horizon"), b["opt"].pop("horizon")
    assert a == b


def test_u_max_option_sets_only_the_torque_bound_of_the_robust_variant(monkeypatch, tmp_path, torch_globals):
    base = _config_of(["--robot", "acrobot"], monkeypatch, tmp_path)
    cfg = _config_of(["--robot", "acrobot", "--u-max", "3"], monkeypatch, tmp_path)
    assert base.u_max == 1.5 and cfg.u_max == 3.0 and cfg.to_dict()["u_max"] == 3.0
    a, b = base.to_dict(), cfg.to_dict()
    a.pop("u_max"), b.pop("u_max")
    assert a == b


@pytest.mark.parametrize("extra", [["--horizon", "1"], ["--horizon", "x"], ["--variant", "report", "--horizon", "150"],
                                   ["--stage", "v3", "--horizon", "150"]])
def test_horizon_option_rejects_bad_values_with_status_2(extra, capsys):
    with pytest.raises(SystemExit) as err:
        train.main(["--robot", "pendubot", *extra])
    assert err.value.code == 2
    assert "--horizon" in capsys.readouterr().err.strip().splitlines()[-1]

