import subprocess
import sys

import pytest
import yaml

from simulator.errors import ParameterError, StageError
from simulator.parameters import KEYS, ModelParameters, identified_parameters
from simulator.stage import load_stage


def test_identified_parameters_values():
    p = identified_parameters()
    assert p.m1 == 0.5234602302310271 and p.r2 == 0.25569305436052964
    assert p.Ir == 6.287203962819607e-05 and p.gr == 6.0 and p.torque_limit == (10.0, 10.0)
    assert p.actuation == (1.0, 1.0)


@pytest.mark.parametrize("robot,tl,act", [("pendubot", (6.0, 0.0), (1.0, 0.0)), ("acrobot", (0.0, 6.0), (0.0, 1.0))])
def test_stage_v2_robots(robot, tl, act):
    p = load_stage("v2").robot_parameters(robot)
    assert p.torque_limit == tl and p.actuation == act and p.robot == robot
    assert (p.Ir, p.b1, p.b2, p.cf1, p.cf2) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert p.m1 * p.r1 == 0.10469204604620541 and p.m2 * p.r2 == 0.1599533219099692


def test_unknown_stage_and_robot():
    with pytest.raises(StageError, match="valid: v2"):
        load_stage("v9")
    with pytest.raises(StageError, match="pendubot"):
        load_stage("v2").robot_parameters("cartpole")


def test_round_trip(tmp_path):
    p = identified_parameters()
    p.save(tmp_path / "model_parameters.yml")
    assert ModelParameters.load(tmp_path / "model_parameters.yml") == p
    assert list(yaml.safe_load((tmp_path / "model_parameters.yml").read_text())) == list(KEYS)


def test_immutable():
    p = identified_parameters()
    with pytest.raises(AttributeError):
        p.m1 = 1.0  # type: ignore[misc]
    assert p.replace(m1=1.0).m1 == 1.0 and p.m1 != 1.0


def _write(tmp_path, **changes):
    data = identified_parameters().to_dict()
    for k, v in changes.items():
        if v is ...:
            data.pop(k)
        else:
            data[k] = v
    path = tmp_path / "p.yml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    "change,message",
    [
        ({"m2": ...}, "key 'm2' is missing"),
        ({"l1": -0.2}, "'l1' must be positive"),
        ({"tl2": -1.0}, "'tl2' must be non-negative"),
        ({"I1": "heavy"}, "'I1' must be a number"),
        ({"b1": float("nan")}, "'b1' must be finite"),
        ({"mass": 1.0}, "unknown key 'mass'"),
    ],
)
def test_bad_files_name_the_key(tmp_path, change, message):
    with pytest.raises(ParameterError, match=message):
        ModelParameters.load(_write(tmp_path, **change))


def test_exponents_without_a_dot_are_numbers(tmp_path):
    """YAML 1.1 reads 5e-1 (an exponent, no dot) as a string; a parameter file means the number. Words and
    non-finite spellings stay errors."""
    text = (tmp_path / "p.yml")
    base = identified_parameters()
    lines = yaml.safe_dump(base.to_dict()).splitlines()
    text.write_text("\n".join("m1: 5e-1" if ln.startswith("m1:") else "b2: -25E-4" if ln.startswith("b2:") else ln
                              for ln in lines) + "\n")
    assert yaml.safe_load(text.read_text())["m1"] == "5e-1"  # what the YAML library gives
    p = ModelParameters.load(text)
    assert p.m1 == 0.5 and p.b2 == -0.0025 and p.m2 == base.m2
    for bad, message in (("nan", "'m1' must be a number"), ("5e-1kg", "'m1' must be a number"),
                         ("1e999", "'m1' must be finite")):
        text.write_text("\n".join(f"m1: {bad}" if ln.startswith("m1:") else ln for ln in lines) + "\n")
        with pytest.raises(ParameterError, match=message):
            ModelParameters.load(text)


def test_null_inertia_defaults_to_point_mass(tmp_path):
    p = ModelParameters.load(_write(tmp_path, I1=None))
    assert p.I1 == pytest.approx(p.m1 * p.r1**2)


def test_not_a_mapping(tmp_path):
    path = tmp_path / "p.yml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ParameterError, match="expected a mapping"):
        ModelParameters.load(path)


def test_cli_bad_file_exits_2_without_traceback(tmp_path):
    path = _write(tmp_path, m1=-1.0)
    proc = subprocess.run(
        [sys.executable, "-m", "simulator", "--robot", "pendubot", "--params", str(path), "--out", str(tmp_path / "o")],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "'m1' must be positive" in proc.stderr
