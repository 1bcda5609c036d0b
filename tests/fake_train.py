"""A stand-in for ``controllers.mcpilco.train`` in the pipeline tests (tests/test_mcpilco_pipeline.py): writes what a
training run writes (``policy.npz``, ``policy.json`` with the command, ``trials/``) after sleeping, or fails.

    python -m tests.fake_train --out DIR [--sleep S] [--fail N] [--interaction S] [--copy SRC] ... [--need FILE]

``--copy SRC`` copies a policy file to ``trials/trial_k.npz`` (k = 1, 2, ... in the order given; the first also to
``policy.npz``); ``--need FILE`` fails unless FILE exists (a step that reads an earlier step's output)."""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--sleep", type=float, default=0.0)
    parser.add_argument("--fail", type=int, default=0)
    parser.add_argument("--interaction", type=float, default=3.0)
    parser.add_argument("--copy", type=Path, action="append", default=[])
    parser.add_argument("--need", type=Path, default=None)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    if args.need is not None and not args.need.is_file():
        print(f"missing {args.need}", file=sys.stderr)
        return 4
    time.sleep(args.sleep)
    if args.fail:
        print("failing as asked", file=sys.stderr)
        return args.fail
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "trials").mkdir(exist_ok=True)
    if args.copy:
        for k, src in enumerate(args.copy, 1):
            shutil.copyfile(src, args.out / "trials" / f"trial_{k}.npz")
        shutil.copyfile(args.copy[0], args.out / "policy.npz")
    else:
        np.savez(args.out / "policy.npz", w=np.zeros(3))
    meta = {"training_command": "python -m tests.fake_train " + " ".join(shlex.quote(a) for a in argv),
            "own_wall_time_s": round(time.perf_counter() - t0, 1), "own_interaction_s": args.interaction,
            "started": time.time() - (time.perf_counter() - t0)}
    (args.out / "policy.json").write_text(json.dumps(meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())
