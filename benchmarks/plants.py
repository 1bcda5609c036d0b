"""Our own families of double-pendulum builds, each a hw-kind stage file (issue 29, Deliver 5).

    python benchmarks/plants.py              # writes benchmarks/plants/{validation,heldout}/*.yml (seed 29)
    python benchmarks/plants.py --check      # exit 1 if the stored files differ from what the seed gives

Two disjoint families drawn from one seed: ``validation`` (settings of a controller or a learner may be chosen on
these plants) and ``heldout`` (no setting is ever chosen on them: they are scored once per change of a recipe and
reported as they come out). ``SeedSequence(seed).spawn(2)`` gives one stream per family; plant i of a family is
the i-th draw of its stream, so adding plants to a family keeps the earlier ones.

A build is drawn from the range of real double-pendulum builds (mcpilco.md section 10), per link i:

* length l_i ~ U(0.2, 0.4) m, mass m_i ~ U(0.3, 0.9) kg;
* centre of mass r_i = l_i U(0.7, 1.0) (the motor and the bearings sit at the link's far end);
* inertia about the joint I_i = m_i r_i^2 (1 + kappa_i), kappa_i ~ U(0.1, 0.6): the point mass at the centre of
  mass plus the link's own spread (radius of gyration about the centre sqrt(kappa_i) r_i), so I_i >= m_i r_i^2;
* Coulomb friction cf_i ~ U(0, 0.2) Nm, viscous damping b_i ~ U(0, 0.05) Nm s/rad;
* one motor inertia Ir ~ U(3e-5, 1e-4) kg m^2 with gear ratio 6.

Each file is a copy of ``simulator/stages/hw.yml`` (its experiments, pulses, sensing, score and design-model rule:
the controllers know geometry, masses and inertias, not friction or motor inertia) with the build as ``overrides``.
Values are rounded to 6 significant digits (the file is the plant).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simulator.stage import load_stage

SEED = 29
FAMILIES = {"validation": 6, "heldout": 6}
FOLDER = ROOT / "benchmarks" / "plants"
HW_FILE = ROOT / "simulator" / "stages" / "hw.yml"
HEADERS = {
    "validation": "# Validation plant {i} of benchmarks/plants.py (seed {seed}): settings of a controller or a learner\n"
                  "# may be chosen on this plant.\n",
    "heldout": "# HELD-OUT plant {i} of benchmarks/plants.py (seed {seed}). No setting of any controller or learner may\n"
               "# be chosen on this plant: it is scored once per change of a recipe and reported as it comes out\n"
               "# (issue 29). Choose on benchmarks/plants/validation/ instead.\n",
}
PREFIX = {"validation": "val", "heldout": "heldout"}


def _round(x: float) -> float:
    return float(f"{x:.6g}")


def draw_build(rng: np.random.Generator) -> dict[str, float]:
    """One build (module docstring): the model-parameter keys it sets."""
    out: dict[str, float] = {}
    for i in (1, 2):
        length = rng.uniform(0.2, 0.4)
        mass = rng.uniform(0.3, 0.9)
        com = length * rng.uniform(0.7, 1.0)
        kappa = rng.uniform(0.1, 0.6)
        out |= {f"m{i}": mass, f"l{i}": length, f"r{i}": com, f"I{i}": mass * com**2 * (1.0 + kappa),
                f"cf{i}": rng.uniform(0.0, 0.2), f"b{i}": rng.uniform(0.0, 0.05)}
    out["Ir"] = rng.uniform(3e-5, 1e-4)
    out["gr"] = 6.0
    order = ("m1", "m2", "l1", "l2", "r1", "r2", "I1", "I2", "b1", "b2", "cf1", "cf2", "Ir", "gr")
    return {k: _round(out[k]) for k in order}


def families(seed: int = SEED, sizes: dict[str, int] | None = None) -> dict[str, list[dict[str, float]]]:
    """The builds of every family: {family: [build, ...]}."""
    sizes = sizes or FAMILIES
    streams = dict(zip(FAMILIES, np.random.SeedSequence(seed).spawn(len(FAMILIES))))
    out = {}
    for fam, n in sizes.items():
        rng = np.random.default_rng(streams[fam])
        out[fam] = [draw_build(rng) for _ in range(n)]
    return out


def stage_text(family: str, i: int, build: dict[str, float], seed: int) -> str:
    """The stage file of plant ``i`` (1-based) of ``family``: hw.yml with this build, name and header."""
    lines = HW_FILE.read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")]  # hw.yml's own header describes hw.yml
    name = f"{PREFIX[family]}{i:02d}"
    values = "\n".join(f"  {k}: {v!r}" for k, v in build.items())
    text = []
    for ln in body:
        if ln.startswith("name:"):
            ln = f"name: {name}"
        elif ln.startswith("description:"):
            ln = f"description: {family} plant {i} of benchmarks/plants.py (seed {seed}), the experiments of stage hw"
        elif ln.startswith("model:"):
            ln = "model: design_C.1_model_1.0          # the file's keys not set below (g, torque limits)"
        elif ln.startswith("overrides:"):
            ln = f"overrides:                           # the build: SI units (benchmarks/plants.py)\n{values}"
        elif "the v2 design model" in ln:
            ln = ln.replace("the v2 design model", "this build without friction and motor inertia")
        text.append(ln)
    return HEADERS[family].format(i=i, seed=seed) + "\n".join(text) + "\n"


def write(seed: int = SEED, folder: Path = FOLDER) -> list[Path]:
    """Write every family's stage files; returns their paths."""
    paths = []
    for fam, builds in families(seed).items():
        for i, build in enumerate(builds, 1):
            path = folder / fam / f"{PREFIX[fam]}{i:02d}.yml"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(stage_text(fam, i, build, seed))
            load_stage(path)  # a valid stage file
            paths.append(path)
    return paths


def stored_paths(family: str, folder: Path = FOLDER) -> list[Path]:
    """The stored stage files of ``family``, in order."""
    return sorted((folder / family).glob("*.yml"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--check", action="store_true", help="compare the stored files with the seed's")
    args = ap.parse_args(argv)
    if args.check:
        bad = [f"{fam}/{PREFIX[fam]}{i:02d}.yml" for fam, builds in families(args.seed).items()
               for i, b in enumerate(builds, 1)
               if not (FOLDER / fam / f"{PREFIX[fam]}{i:02d}.yml").is_file()
               or (FOLDER / fam / f"{PREFIX[fam]}{i:02d}.yml").read_text() != stage_text(fam, i, b, args.seed)]
        print("stored plants match the seed" if not bad else f"differ from seed {args.seed}: {', '.join(bad)}")
        return 1 if bad else 0
    for p in write(args.seed):
        print(p.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
