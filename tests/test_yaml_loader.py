"""simulator.yaml_loader.load_yaml, the one loader of the project's YAML: the objects ``yaml.safe_load`` reads
(types included) for every YAML file shipped in the repository, one-line errors, and two refusals (a repeated
key, an alias); simulator.errors.shown cuts a value before it formats it."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from simulator.errors import YAMLInputError, shown
from simulator.yaml_loader import _StrictLoader, load_yaml

ROOT = Path(__file__).resolve().parents[1]
#: every YAML file the project reads (mkdocs.yml is MkDocs' own, with its tags)
SHIPPED = sorted(p for p in subprocess.run(["git", "ls-files", "*.yml", "*.yaml"], cwd=ROOT, capture_output=True,
                                           text=True, check=True).stdout.split() if p != "mkdocs.yml")


def typed(value: Any) -> Any:
    """``value`` with the type of every leaf spelled out (so 1, 1.0 and True differ, as they do to the code)."""
    if isinstance(value, dict):
        return {typed(k): typed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [typed(v) for v in value]
    return (type(value).__name__, repr(value))


def laughs(levels: int = 9, width: int = 9) -> str:
    """A "billion laughs" document: ``width ** levels`` strings from a few hundred bytes of nested aliases."""
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + f"\nname: *l{levels}\n"


def test_the_shipped_files_are_many():
    names = {Path(p).name for p in SHIPPED}
    assert {"v2.yml", "v3.yml", "hw.yml", "mcpilco.yml", "published_v2.yml", "lqr.yml", "trajopt.yml"} <= names
    assert len(SHIPPED) >= 30


@pytest.mark.parametrize("path", SHIPPED)
def test_every_shipped_file_reads_as_safe_load_reads_it(path):
    text = (ROOT / path).read_text(encoding="utf-8")
    assert typed(load_yaml(text, path)) == typed(yaml.safe_load(text))


@pytest.mark.parametrize("path", SHIPPED)
def test_no_shipped_file_repeats_a_key(path):
    load_yaml((ROOT / path).read_text(encoding="utf-8"))


@pytest.mark.parametrize("text", ["a: 1\nb: [2, 3.0, yes, null, '4', 1e-3, 0x10, .inf, 2026-12-16]\n",
                                  "- {x: ~}\n- !!str 5\n- 010\n", "", "a: &x 1\nb: 2\n", "<<: {a: 1}\nb: 2\n"])
def test_same_objects_for_yaml_1_1_corner_cases(text):
    assert typed(load_yaml(text)) == typed(yaml.safe_load(text))


@pytest.mark.parametrize(("text", "problem"), [
    ("a: 1\na: 2\n", "repeated key 'a' at line 2, column 1"),
    ("top:\n  x: 1\n  y: 2\n  x: 3\n", "repeated key 'x' at line 4, column 3"),
    ("- {k: 1, k: 1}\n", "repeated key 'k'"),
    ("1: a\n1.0: b\n", "repeated key 1.0"),  # equal keys to Python: the dict would keep one
    ("a: &x [1, 2]\nb: *x\n", "aliases are not allowed"),
    ("base: &b {dt: 0.002}\nstage:\n  <<: *b\n", "aliases are not allowed"),
    ("x: &a [*a]\n", "aliases are not allowed"),
    ("a: [1, 2\n", "while parsing a flow sequence"),
    ("a: !!python/object:os.system x\n", "could not determine a constructor"),
    ("\tb: 1\n", "found character that cannot start any token"),
    ("d: 2026-13-45\n", "a value cannot be read (ValueError: month must be in 1..12)"),
    ("n: " + "9" * 5000 + "\n", "a value cannot be read (ValueError: Exceeds the limit"),
    ("- a\n---\n- b\n", "expected a single document"),
])
def test_a_refused_text_is_one_line_naming_the_problem(text, problem):
    with pytest.raises(YAMLInputError) as err:
        load_yaml(text)
    message = str(err.value)
    assert problem in message and len(message.splitlines()) == 1 and len(message) < 200, message


def test_safe_load_takes_what_the_loader_refuses():
    """What the two refusals change: safe_load keeps the last repeated key, and expands aliases."""
    assert yaml.safe_load("a: 1\na: 2\n") == {"a": 2}
    assert yaml.safe_load("a: &x [1]\nb: *x\n") == {"a": [1], "b": [1]}


def test_a_billion_laughs_is_refused_before_any_value_is_expanded():
    text = laughs()
    assert len(text) < 600
    with pytest.raises(YAMLInputError, match="aliases are not allowed") as err:
        load_yaml(text)
    assert len(str(err.value)) < 200


def test_the_c_parser_is_used_where_pyyaml_has_it():
    if not getattr(yaml, "__with_libyaml__", False):
        pytest.skip("PyYAML without libyaml here")
    assert issubclass(_StrictLoader, yaml.CSafeLoader)


def test_shown_cuts_a_value_before_formatting_it():
    """A value standing for 9**9 strings (as an expanded billion laughs would be) is shown in at most 60
    characters; formatting all of it would take minutes and gigabytes."""
    value: Any = ["lol"] * 9
    for _ in range(8):
        value = [value] * 9
    text = shown(value)
    assert len(text) <= 60 and text.startswith("[[[") and text.endswith("...")
    assert shown({"k" * 10**6: "v" * 10**6}).startswith("{'kkkk") and len(shown("x" * 10**7)) <= 60
    assert shown(10**100_000) == "an integer of 332193 bits"  # repr() of it raises ValueError
    assert shown("a\nb") == "'a\\nb'" and shown(1.5) == "1.5"
