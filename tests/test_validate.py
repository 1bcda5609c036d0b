"""simulator.validate, the one validator of typed YAML: each check returns the normalised value or raises its
document's error class with one line naming the key, the offending value cut before it is formatted. (The stage
files' checks, which use it, are tested in tests/test_stages.py; the controller options' in
tests/test_options_and_checkpoints.py.)"""

from __future__ import annotations

import pytest

from simulator.errors import ConfigError, StageError
from simulator.validate import Checker, coerce, is_number

C = Checker("robust.yml")


@pytest.mark.parametrize(("call", "message"), [
    (lambda: C.mapping({"a": 1, "z": 2}, "cost", ("a",), ("b",)), "robust.yml: 'cost.z' is not a key of this section (valid: a, b)"),
    (lambda: C.mapping({}, "cost", ("a",)), "robust.yml: 'cost.a' is missing"),
    (lambda: C.mapping([1], "cost", ()), "robust.yml: 'cost' must be a mapping, got [1]"),
    (lambda: C.number(True, "k"), "robust.yml: 'k' must be a finite number, got True"),
    (lambda: C.number(float("nan"), "k"), "robust.yml: 'k' must be a finite number, got nan"),
    (lambda: C.number(2.5, "n", integer=True), "robust.yml: 'n' must be an integer, got 2.5"),
    (lambda: C.number(0, "dt", positive=True), "robust.yml: 'dt' must be positive, got 0"),
    (lambda: C.number(-1, "sigma", low=0.0), "robust.yml: 'sigma' must be >= 0, got -1"),
    (lambda: C.probability(1.5, "top"), "robust.yml: 'top' must be at most 1, got 1.5"),
    (lambda: C.interval([2, 1], "k"), "robust.yml: 'k' must be [low, high] with low <= high, got [2, 1]"),
    (lambda: C.interval([0.1], "k"), "robust.yml: 'k' must be a list of 2 numbers, got [0.1]"),
    (lambda: C.interval([-1, 1], "k", low=0.0), "robust.yml: 'k[0]' must be >= 0, got -1"),
    (lambda: C.text("x", "mode", ("vel", "posvel")), "robust.yml: 'mode' must be one of vel, posvel, got 'x'"),
    (lambda: C.flag("yes", "on"), "robust.yml: 'on' must be true or false, got 'yes'"),
    (lambda: C.numbers_by_key({"m9": 1.0}, "overrides", ("m1", "m2"), "model parameter"),
     "robust.yml: 'overrides.m9' is not a model parameter (valid: m1 m2)"),
    (lambda: C.typed("sometimes", "Qf", "floats|lqr"), "robust.yml: 'Qf' expected floats or lqr, got 'sometimes'"),
])
def test_a_failed_check_is_one_line_naming_the_key(call, message):
    with pytest.raises(ConfigError) as err:
        call()
    assert str(err.value) == message


def test_checks_return_normalised_values():
    assert C.number(3, "n", integer=True) == 3.0 and isinstance(C.number(3, "n"), float)
    assert C.interval([0, 1], "k") == (0.0, 1.0)
    assert C.probability(1, "p") == 1.0
    assert C.numbers_by_key({"m1": 2}, "o", ("m1",)) == {"m1": 2.0}
    assert C.typed([1, 2], "Q", "floats") == [1.0, 2.0] and C.typed("lqr", "Qf", "floats|lqr") == "lqr"


def test_the_document_chooses_its_error_class():
    with pytest.raises(StageError, match="^stage file my.yml: 'dt' must be positive"):
        Checker("stage file my.yml", StageError).number(-1.0, "dt", positive=True)


def test_a_huge_value_is_cut_before_it_is_formatted():
    value = [[list(range(1000))] * 1000] * 1000  # a billion numbers (shared lists)
    with pytest.raises(ConfigError) as err:
        C.text(value, "name")
    assert len(str(err.value)) < 120 and str(err.value).endswith("...")
    with pytest.raises(ConfigError, match="an integer of 1329 bits"):
        C.number(10**400, "n")  # a float would overflow, repr() would refuse


def test_coerce_takes_the_first_type_of_the_union_that_fits(tmp_path):
    path = tmp_path / "p.npz"
    path.write_bytes(b"")
    assert coerce(1, "float") == 1.0 and coerce(1, "int|float") == 1 and isinstance(coerce(1, "int|float"), int)
    assert coerce(str(path), "path") == str(path.resolve())
    with pytest.raises(ConfigError, match="does not exist"):
        coerce(str(tmp_path / "missing.npz"), "path")
    with pytest.raises(ValueError, match="expected int, got 2.5"):  # a ConfigError is a ValueError
        coerce(2.5, "int")
    assert not is_number(True) and not is_number(float("inf")) and not is_number(10**400) and is_number(-2)
