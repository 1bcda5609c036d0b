"""The training command is safe to start: its default output is under runs/ (never trained_policies/), its bar
has a total (and so an ETA) with the first model fit shown as its own step, and Ctrl-C (a real SIGINT to a real
``python -m controllers.mcpilco.train``) ends it with one line and exit status 130, the finished trials kept."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import yaml

from tests.cli import ROOT, env

#: a tiny recipe (eager torch): trials of a few steps, many of them, so that the run is still going when stopped
TINY = {"n_trials": 40, "steps": [3], "explore_seconds": 1.0, "trial_seconds": 1.0, "n_basis": 20,
        "model": {"n_inducing": 10, "hyper_steps": 5}, "opt": {"n_particles": 24, "horizon": 15, "compile": False},
        "starts": {"reset_pool": 30}, "check_particles": 40}


def test_ctrl_c_exits_130_with_one_line_and_keeps_the_finished_trials(tmp_path):
    settings = tmp_path / "tiny.yml"
    settings.write_text(yaml.safe_dump({"common": TINY}))
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "controllers.mcpilco.train", "--robot", "pendubot", "--stage", "v3",
                             "--out", str(out), "--settings", str(settings)], cwd=ROOT, env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while not (out / "trials" / "trial_2.npz").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-2000:]
    last = err.strip().splitlines()[-1]
    assert last.startswith("interrupted: the finished trials are kept in "), err[-2000:]
    assert (out / "trials" / "trial_1.npz").is_file() and not (out / "policy.npz").exists()
    assert "interrupted" in (out / "train.log").read_text()
    assert "first step after" in (out / "train.log").read_text()
    assert f"/{40 * 3}" in err  # the bar's total: 40 trials x 3 steps


def test_default_output_is_under_runs(tmp_path, monkeypatch, capsys, torch_globals):
    """Without --out the run goes to <project>/runs/train/<robot>_<recipe>_seed<N> (the project root moved to a
    temporary folder; the learning loop replaced by one that is interrupted at once)."""
    import pytest

    from controllers.mcpilco import train

    seen = {}

    def interrupted(rec, seed, init, out, *args, **kwargs):
        seen["out"] = out
        raise KeyboardInterrupt

    monkeypatch.setattr(train, "PROJECT_ROOT", tmp_path)
    monkeypatch.setattr(train, "learn", interrupted)
    with pytest.raises(SystemExit) as done:
        train.main(["--robot", "pendubot", "--seed", "4"])
    assert done.value.code == 130
    assert seen["out"] == tmp_path / "runs" / "train" / "pendubot_robust_seed4"
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("interrupted: ")
