"""Stage files are the whole definition: v2, v3 and hw load and validate, a user's copy works end to end through
the real CLI, and a broken one is a one-line error (exit status 2) naming the bad key."""

from __future__ import annotations

import copy
import csv
import hashlib
import json
from pathlib import Path

import pytest
import yaml

from simulator.errors import StageError
from simulator.stage import available_stages, load_stage
from tests.cli import ROOT, assert_one_line_error, cli


def test_packaged_stages_load_with_their_kind_and_file_hash():
    assert available_stages()[:3] == ["v2", "v3", "hw"]
    for name in ("v2", "v3", "hw"):
        st = load_stage(name)
        assert st.kind == name and st.name == name
        data = (ROOT / "simulator" / "stages" / f"{name}.yml").read_bytes()
        assert st.sha256 == hashlib.sha256(data).hexdigest()
    assert load_stage("v3").t_final == 60.0 and load_stage("v3").v3["controller_passive_limit"] == 0.0
    hw = load_stage("hw")
    assert hw.robot_parameters("pendubot").cf1 == 0.16 and hw.robot_parameters("pendubot").Ir > 0
    assert hw.controller_parameters("pendubot").cf1 == 0.0  # controllers are built on the design model


def test_a_copied_file_has_the_hash_of_its_own_bytes(tmp_path):
    path = tmp_path / "mine.yml"
    path.write_bytes((ROOT / "simulator" / "stages" / "v2.yml").read_bytes() + b"\n# my copy\n")
    st = load_stage(path)
    assert st.sha256 == hashlib.sha256(path.read_bytes()).hexdigest() != load_stage("v2").sha256
    assert st.source == str(path.resolve()) and st.raw == load_stage("v2").raw


def test_a_file_is_parsed_once_until_its_bytes_change_and_each_load_gets_its_own_contents(tmp_path, monkeypatch):
    import simulator.stage as stage_module

    parsed = []
    real = stage_module._parse
    monkeypatch.setattr(stage_module, "_parse", lambda data, where, packaged=False: parsed.append(where) or
                        real(data, where, packaged))
    path = tmp_path / "mine.yml"
    text = (ROOT / "simulator" / "stages" / "v2.yml").read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    first = load_stage(path)
    first.raw["robustness"]["model"]["n_values"] = 999  # a caller's change stays in its own Stage
    second = load_stage(str(path))
    assert len(parsed) == 1 and second.raw == load_stage("v2").raw and second.raw is not first.raw
    path.write_text(text.replace("t_final: 10.0", "t_final: 8.0"), encoding="utf-8")  # same file, new bytes
    edited_stage = load_stage(path)
    assert len(parsed) == 2 and edited_stage.t_final == 8.0 and edited_stage.sha256 != second.sha256
    (tmp_path / "other").mkdir()
    moved = tmp_path / "other" / "mine.yml"  # the same bytes elsewhere: its own entry (source is the path)
    moved.write_text(text, encoding="utf-8")
    assert load_stage(moved).source == str(moved.resolve()) and len(parsed) == 3
    path.write_text("kind: v2\n", encoding="utf-8")  # an invalid file fails on every load, never cached
    for _ in range(2):
        with pytest.raises(StageError, match="is missing"):
            load_stage(path)
    assert len(parsed) == 5
    packaged = load_stage("v2")
    packaged.raw["dt"] = 1.0
    assert load_stage("v2").raw["dt"] == 0.002 and load_stage("v2").dt == 0.002
    monkeypatch.setattr(stage_module, "_FILES", {})  # bounded: a process loading many files keeps a few
    monkeypatch.setattr(stage_module, "_FILES_KEPT", 3)
    for i in range(7):
        path.write_text(text + f"# copy {i}\n", encoding="utf-8")
        assert load_stage(path).sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
        assert len(stage_module._FILES) <= 3


def test_sections_of_another_kind_are_refused():
    with pytest.raises(StageError, match="kind v3.*no 'robustness' section"):
        _ = load_stage("v3").robustness
    with pytest.raises(StageError, match="kind v2.*no 'v3' section"):
        _ = load_stage("v2").v3


def edited(name: str, change) -> dict:
    raw = copy.deepcopy(load_stage(name).raw)
    change(raw)
    return raw


def _del(keys):
    def change(raw):
        d = raw
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
    return change


def _set(keys, value):
    def change(raw):
        d = raw
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return change


BROKEN = [
    ("v2", _del(["dt"]), "'dt' is missing"),
    ("v2", _set(["dt"], -0.002), "'dt' must be positive"),
    ("v2", _set(["dt"], 0), "'dt' must be positive"),
    ("v2", _set(["dt"], "fast"), "'dt' must be a finite number"),
    ("v2", _set(["kind"], "v4"), "'kind' must be one of v2, v3, hw"),
    ("v2", _del(["kind"]), "'kind' is missing"),
    ("v2", _set(["t_final"], -1.0), "'t_final' must be after t0"),
    ("v2", _set(["x0"], [0, 0]), "'x0' must be a list of 4 numbers"),
    ("v2", _set(["integrator"], "leapfrog"), "'integrator' must be one of"),
    ("v2", _set(["model"], "design_Z"), "'model' must be one of"),
    ("v2", _set(["speed"], 3), "'speed' is not a key"),
    ("v2", _set(["overrides", "mass"], 1.0), "'overrides.mass' is not a model parameter"),
    ("v2", _set(["robots", "pendubot", "tl1"], -6.0), "'robots.pendubot.tl1' must be >= 0"),
    ("v2", _set(["robots", "cartpole"], {"tl1": 1.0, "tl2": 0.0}), "'robots.cartpole' is not a key"),
    ("v2", _set(["overrides", "m1"], -1.0), "plant of stage v2: parameter 'm1' must be positive"),
    ("v2", _del(["robustness", "delay"]), "'robustness.delay' is missing"),
    ("v2", _set(["robustness", "torque_noise", "repetitions"], 2.5), "'robustness.torque_noise.repetitions' must be an integer"),
    ("v2", _set(["robustness", "measurement_noise", "mode"], "pos"), "'robustness.measurement_noise.mode' must be one of"),
    ("v2", _set(["performance", "normalisations", "energy"], 0.0), "'performance.normalisations.energy' must be positive"),
    ("v2", _set(["performance", "weights", "speed"], 1.0), "'performance.weights.speed' is not a key"),
    ("v2", _set(["robustness", "perturbation", "sigma"], [0.1, 0.05]), "'robustness.perturbation.sigma' must be [low, high]"),
    ("v3", _del(["v3", "pid", "dt"]), "'v3.pid.dt' is missing"),
    ("v3", _set(["v3", "pid", "dt"], 0.0), "'v3.pid.dt' must be positive"),
    ("v3", _set(["v3", "controller_passive_limit"], True), "'v3.controller_passive_limit' must be a finite number"),
    ("v3", _set(["v3", "n_resets"], 1.5), "'v3.n_resets' must be an integer"),
    ("v3", _set(["robustness"], {}), "'robustness' is not a key"),
    ("hw", _set(["hw", "pulses", "on_both_joints"], "yes"), "'hw.pulses.on_both_joints' must be true or false"),
    ("hw", _set(["hw", "measurement_noise", "sigma"], -0.05), "'hw.measurement_noise.sigma' must be >= 0"),
    ("hw", _del(["performance"]), "'performance' is missing"),
]


@pytest.mark.parametrize("name,change,message", BROKEN, ids=[m for _, _, m in BROKEN])
def test_broken_stage_files_are_one_line_errors_naming_the_key(tmp_path, name, change, message):
    path = tmp_path / "broken.yml"
    path.write_text(yaml.safe_dump(edited(name, change)))
    with pytest.raises(StageError) as err:
        load_stage(path)
    text = str(err.value)
    assert message in text and str(path) in text and len(text.splitlines()) == 1, text


@pytest.mark.parametrize("content,message", [
    (b"name: [unclosed\n", "not valid yaml"),
    (b"- just\n- a list\n", "expected a mapping of stage keys"),
    ("name: v2 # \u00e9\n".encode("latin-1"), "not a UTF-8 text file"),
])
def test_unreadable_stage_files(tmp_path, content, message):
    path = tmp_path / "bad.yml"
    path.write_bytes(content)
    with pytest.raises(StageError, match=message):
        load_stage(path)
    with pytest.raises(StageError, match="does not exist"):
        load_stage(tmp_path / "missing.yml")


# ------------------------------------------------------------------------------------------------ through the CLI
def write_stage(tmp_path: Path, raw: dict, name: str = "mine.yml") -> Path:
    path = tmp_path / name
    path.write_text("# a user's stage: v2 with 15 s runs\n" + yaml.safe_dump(raw, sort_keys=False))
    return path


def test_a_user_stage_file_works_end_to_end_through_the_cli(tmp_path):
    raw = edited("v2", _set(["t_final"], 15.0))
    raw["name"] = "v2_15s"
    path = write_stage(tmp_path, raw)
    out = tmp_path / "out"
    proc = cli("--controller", "tvlqr", "--robot", "pendubot", "--stage", str(path), "--criteria", "performance",
               "--out", str(out), "--quiet", "--jobs", "1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    scores = json.loads((out / "scores.json").read_text())
    assert scores["stage"] == "v2_15s" and scores["performance"]["swingup_success"] == 1
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == 1 + 7500 and abs(float(rows[-1][0]) - 14.998) < 1e-9
    assert (out / "timeseries.png").is_file() and (out / "swingup.gif").is_file()


def test_a_user_stage_with_its_own_sweeps_runs_the_robustness_it_defines(tmp_path):
    def change(raw):
        raw["name"] = "small"
        rob = raw["robustness"]
        rob["model"]["n_values"] = 3
        rob["model"]["parameters"] = rob["model"]["parameters"][:2]
        rob["measurement_noise"].update(n=3, repetitions=2)
        rob["torque_noise"].update(n=2, repetitions=2)
        rob["responsiveness"]["n"] = rob["delay"]["n"] = 3
        rob["perturbation"]["n_profiles"] = 4
    path = write_stage(tmp_path, edited("v2", change))
    out = tmp_path / "out"
    proc = cli("--controller", "lqr", "--robot", "acrobot", "--stage", str(path), "--out", str(out), "--quiet",
               "--jobs", "1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / "robustness_runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 + 6 + 4 + 3 + 3 + 4
    assert json.loads((out / "scores.json").read_text())["stage"] == "small"
    assert (out / "model_robustness.png").is_file()


@pytest.mark.parametrize("change,message", [
    (_set(["dt"], -0.002), "'dt' must be positive"),
    (_del(["goal"]), "'goal' is missing"),
    (_set(["robustness", "model", "parameters"], "all"), "'robustness.model.parameters' must be a non-empty list"),
])
def test_a_broken_user_stage_is_a_one_line_error_with_exit_status_2(tmp_path, change, message):
    path = write_stage(tmp_path, edited("v2", change))
    out = tmp_path / "out"
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--stage", str(path), "--out",
                              str(out), "--quiet"), message, str(path))
    assert not (out / "scores.json").exists()
    assert_one_line_error(cli("--trajectory", str(tmp_path / "x.csv"), "--robot", "pendubot", "--stage", str(path)),
                          message)


def test_a_stage_of_another_kind_runs_through_the_same_api_and_v2_options_are_one_line_errors(tmp_path):
    import scoring
    from simulator.common import HarnessError

    ev = scoring.evaluate("lqr", "pendubot", stage="v3", runs=1, progress=False)  # the one API (tests/test_one_api.py)
    assert ev.kind == "v3" and ev.robustness is None
    with pytest.raises(HarnessError, match="params does not apply to stage v3"):
        scoring.evaluate("lqr", "pendubot", stage="v3", params="x.yml", progress=False)
    assert_one_line_error(cli("--controller", "lqr", "--robot", "pendubot", "--stage", str(tmp_path / "none.yml"),
                              "--out", str(tmp_path / "o"), "--quiet"), "does not exist")
