"""``python -m leaderboard.migrate [FOLDER ...]``: bring stored ``scores.json`` files to the one schema of every
stage (:mod:`scoring.evaluation`): a v2 result's ``"seed": N`` becomes ``"seeds": [N]`` and ``"kind": "v2"`` is
added before it; a v3 / hw result's ``controller`` written as ``path/file.py:NAME`` becomes ``file.NAME``. Every
value stays as it is (numbers are written back with the same digits); a file already in the schema is left
untouched. Default folder: ``leaderboard/results``. ``--check``: list what would change, exit 1 if anything would.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from scoring.evaluation import controller_label
from simulator.common import write_atomic

RESULTS = Path(__file__).resolve().parent / "results"


def migrated(scores: dict[str, Any]) -> dict[str, Any]:
    """The content in the one schema (the same dict when it is in it already)."""
    if "kind" in scores and "seeds" in scores and "seed" not in scores:
        label = controller_label(str(scores.get("controller", "")))
        return scores if label == scores.get("controller") else {**scores, "controller": label}
    out: dict[str, Any] = {}
    for key, value in scores.items():
        if key == "seed":
            out["kind"] = scores.get("kind", "v2")
            out["seeds"] = [value]
        elif key == "seeds":
            out.setdefault("kind", scores.get("kind", "v2"))
            out["seeds"] = value
        elif key != "kind" or "seed" not in scores:
            out[key] = value
    return out


def _indent(text: str) -> int:
    second = text.split("\n", 2)[1] if "\n" in text else ""
    return len(second) - len(second.lstrip(" ")) or 2


def migrate(folders: list[Path], check: bool = False) -> list[Path]:
    """The ``scores.json`` files under ``folders`` that change (rewritten unless ``check``)."""
    changed = []
    for folder in folders:
        for path in sorted(folder.rglob("scores.json")):
            text = path.read_text()
            scores = json.loads(text)
            if not isinstance(scores, dict) or "robot" not in scores:
                continue
            new = migrated(scores)
            if new == scores and list(new) == list(scores):
                continue
            changed.append(path)
            if not check:
                tail = "\n" if text.endswith("\n") else ""
                write_atomic(path, json.dumps(new, indent=_indent(text)) + tail)
    return changed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m leaderboard.migrate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="*", type=Path, default=[RESULTS])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args(argv)
    missing = [f for f in args.folders if not f.is_dir()]
    if missing:
        print(f"error: {missing[0]}: no such folder", file=sys.stderr)
        return 2
    changed = migrate(args.folders, check=args.check)
    for path in changed:
        print(("would migrate " if args.check else "migrated ") + str(path))
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
