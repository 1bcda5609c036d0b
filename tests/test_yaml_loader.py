"""simulator.common.load_packaged_yaml (libyaml's parser for the files shipped with the package) reads every
shipped YAML file to the same objects as yaml.safe_load, types included, and a text it rejects to the same error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from simulator.common import load_packaged_yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGED = sorted(p for folder in ("simulator", "controllers", "leaderboard", "scoring")
                  for p in (ROOT / folder).rglob("*.yml"))


def typed(value: Any) -> Any:
    """``value`` with the type of every leaf spelled out (so 1, 1.0 and True differ, as they do to the code)."""
    if isinstance(value, dict):
        return {typed(k): typed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [typed(v) for v in value]
    return (type(value).__name__, repr(value))


def test_the_packaged_files_are_many():
    names = {p.name for p in PACKAGED}
    assert {"v2.yml", "v3.yml", "hw.yml", "deploy.yml", "published_v2.yml"} <= names
    assert len(PACKAGED) >= 15


@pytest.mark.parametrize("path", PACKAGED, ids=lambda p: str(p.relative_to(ROOT)))
def test_same_objects_as_safe_load(path):
    text = path.read_text(encoding="utf-8")
    assert typed(load_packaged_yaml(text)) == typed(yaml.safe_load(text))


@pytest.mark.parametrize("text", ["a: 1\nb: [2, 3.0, yes, null, '4', 1e-3, 0x10, .inf, 2026-12-16]\n",
                                  "- {x: ~}\n- !!str 5\n- 010\n", ""])
def test_same_objects_for_yaml_1_1_corner_cases(text):
    assert typed(load_packaged_yaml(text)) == typed(yaml.safe_load(text))


@pytest.mark.parametrize("text", ["a: [1, 2\n", "a: 1\n a: 2\n", "a: !!python/object:os.system x\n", "\tb: 1\n"])
def test_a_rejected_text_fails_as_safe_load_fails(text):
    with pytest.raises(yaml.YAMLError) as expected:
        yaml.safe_load(text)
    with pytest.raises(yaml.YAMLError) as got:
        load_packaged_yaml(text)
    assert str(got.value) == str(expected.value)


def test_the_c_parser_is_used_where_pyyaml_has_it(monkeypatch):
    if not getattr(yaml, "__with_libyaml__", False):
        pytest.skip("PyYAML without libyaml here")
    calls = []
    real = yaml.load

    def spy(text, Loader):
        calls.append(Loader)
        return real(text, Loader=Loader)

    monkeypatch.setattr(yaml, "load", spy)
    assert load_packaged_yaml("a: 1\n") == {"a": 1}
    assert calls == [yaml.CSafeLoader]
