"""Randomised particles for the robust MC-PILCO variant: per-particle disturbances drawn at every rollout from the
training distribution of ``robust.yml`` (beside this module), covering the benchmark's families (benchmark.md C.4,
B.6), and the per-particle start states.

How each 2 ms disturbance of the benchmark enters the 20 ms particle step (checked against the 500 Hz simulator in
``tests/test_mcpilco_randomise.py``):

* **plant parameters**: per-particle plant constants in the prior mean Ts q''(x, u; theta_n); the GP residual is
  the nominal one learnt from data (the randomisation acts around it);
* **velocity noise**: one N(0, sigma^2) draw per policy call on the velocities the policy sees (the policy is only
  called every 20 ms, so this is exactly the benchmark's effect);
* **torque channel sub-stepped at 2 ms**: responsiveness (applied = last + k (commanded - last)), torque noise (a
  new draw every 2 ms), clipping to the torque limit and the pulse added after the clip are stepped 10 times per
  particle step exactly as the simulator does; the state update uses the mean applied torque over the 20 ms (the
  GP input is that mean torque, too);
* **delay**: the policy input is the particle state ``d`` seconds back, linearly interpolated between the stored
  20 ms particle states (before t = 0: the start state);
* **pulses**: a gaussian pulse a exp(-(t - mu)^2 / (2 s^2)) on the actuated joint, evaluated on the 2 ms grid of the
  torque channel (passive-joint pulses have no effect in the benchmark, Q1).
"""

from __future__ import annotations

import dataclasses
import math
from importlib import resources
from typing import Any

import torch

from simulator import plant
from simulator.errors import (
    RandomiseConfigError,
)
from simulator.parameters import ModelParameters
from simulator.validate import Checker
from simulator.yaml_loader import load_yaml

FAMILIES = ("params", "velocity_noise", "torque_noise", "responsiveness", "delay", "pulses")
REL_KEYS = ("m1r1", "I1", "m2r2", "m2", "I2")
ABS_KEYS = ("Ir", "b1", "cf1", "b2", "cf2")
COST_TERMS = ("velocity", "torque", "torque_change", "energy", "top_velocity")
SUBSTEPS = 10  # simulator steps of 2 ms per particle step of 20 ms


def default_config() -> dict[str, Any]:
    """``robust.yml`` as a dict (validated)."""
    text = resources.files("controllers.mcpilco.learning").joinpath("particles", "robust.yml").read_text()
    return validate_config(load_yaml(text) or {}, "robust.yml")


def all_off(config: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``config`` with every family off, no cost term and all particles hanging."""
    cfg = {k: (dict(v) if isinstance(v, dict) else v) for k, v in config.items()}
    for fam in FAMILIES:
        cfg[fam]["enabled"] = False
    cfg["starts"].update(top=0.0, along=0.0)
    cfg["cost"] = {k: 0.0 for k in COST_TERMS}
    return cfg


#: each family's keys beside ``enabled`` and ``probability``
FAMILY_KEYS = {"params": ("relative", "absolute"), "velocity_noise": ("sigma",), "torque_noise": ("sigma",),
               "responsiveness": ("k",), "delay": ("seconds",), "pulses": ("amplitude", "sigma", "centre")}
#: (key, default, lowest bound) of the families' ranges
RANGES = {"velocity_noise": (("sigma", [0.0, 0.0], 0.0),), "torque_noise": (("sigma", [0.0, 0.0], 0.0),),
          "responsiveness": (("k", [1.0, 1.0], 0.0),), "delay": (("seconds", [0.0, 0.0], 0.0),),
          "pulses": (("amplitude", [0.5, 5.0], 0.0), ("sigma", [0.05, 0.1], 1e-6), ("centre", [0.0, 1.0], 0.0))}


def validate_config(raw: Any, source: str = "robust.yml") -> dict[str, Any]:
    """Check every key and range (with :class:`simulator.validate.Checker`); returns a normalised dict. Raises
    :class:`RandomiseConfigError` (one line)."""
    check = Checker(source, RandomiseConfigError)
    check.mapping(raw, "", (), (*FAMILIES, "starts", "cost"))
    out: dict[str, Any] = {}
    for fam in FAMILIES:
        sec = check.mapping(raw.get(fam) or {"enabled": False}, fam, (), ("enabled", "probability", *FAMILY_KEYS[fam]))
        s: dict[str, Any] = {"enabled": check.flag(sec.get("enabled", False), f"{fam}.enabled"),
                             "probability": check.probability(sec.get("probability", 1.0), f"{fam}.probability")}
        if fam == "params":
            for name, keys, low in (("relative", REL_KEYS, 0.01), ("absolute", ABS_KEYS, None)):
                table = check.mapping(sec.get(name) or {}, f"params.{name}", (), keys)
                s[name] = {k: check.interval(v, f"params.{name}.{k}", low=low) for k, v in table.items()}
            if "Ir" in s["absolute"] and s["absolute"]["Ir"][0] < 0:
                check.fail("params.absolute.Ir", "must be >= 0")
        for key, default, low in RANGES.get(fam, ()):
            s[key] = check.interval(sec.get(key, default), f"{fam}.{key}", low=low)
        if fam == "delay" and s["seconds"][1] > 0.04 + 1e-12:
            check.fail("delay.seconds", "must be at most 0.04 s (2 particle steps)")
        out[fam] = s
    st = check.mapping(raw.get("starts") or {}, "starts", (), ("top", "top_sigma", "along", "along_sigma"))
    starts: dict[str, Any] = {k: check.probability(st.get(k, 0.0), f"starts.{k}") for k in ("top", "along")}
    for key in ("top_sigma", "along_sigma"):
        starts[key] = check.numbers(st.get(key, [0.0] * 4), f"starts.{key}", 4, low=0.0)
    if starts["top"] + starts["along"] > 1.0:
        check.fail("starts", "top + along must be at most 1")
    out["starts"] = starts
    cost = check.mapping(raw.get("cost") or {}, "cost", (), COST_TERMS)
    out["cost"] = {k: check.number(cost.get(k, 0.0), f"cost.{k}", low=0.0) for k in COST_TERMS}
    return out


@dataclasses.dataclass
class Draw:
    """One rollout's per-particle disturbances (None: family off). Shapes: N particles, H-1 particle steps."""

    constants: plant.PlantConstants | None  # entries: floats or tensors [N]
    vel_sigma: torch.Tensor | None  # [N]
    vel_z: torch.Tensor | None  # [H-1, N, 2]
    torque_sigma: torch.Tensor | None  # [N]
    torque_z: torch.Tensor | None  # [H-1, SUBSTEPS, N]
    k: torch.Tensor | None  # [N]
    delay_w: torch.Tensor | None  # [N, 3]: weights of x_t, x_{t-1}, x_{t-2}
    pulse: torch.Tensor | None  # [H-1, SUBSTEPS, N] Nm on the actuated joint

    @property
    def torque_channel(self) -> bool:
        return self.torque_sigma is not None or self.k is not None or self.pulse is not None


def _uniform(n: int, lo: float, hi: float, gen: torch.Generator) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(n, generator=gen, dtype=torch.float64)


def _active(n: int, p: float, gen: torch.Generator) -> torch.Tensor:
    return torch.rand(n, generator=gen, dtype=torch.float64) < p


def particle_constants(params: ModelParameters, factors: dict[str, torch.Tensor], values: dict[str, torch.Tensor]):
    """Plant constants with per-particle parameters (the same formulas as :func:`simulator.plant.constants`; the
    benchmark's products m1 r1 and m2 r2 change r1 and r2)."""
    one = torch.ones_like(next(iter({**factors, **values}.values())))
    p = params
    m2 = p.m2 * factors.get("m2", one)
    r1 = p.r1 * factors.get("m1r1", one)
    r2 = p.r2 * factors.get("m2r2", one)
    I1 = p.I1 * factors.get("I1", one)
    I2 = p.I2 * factors.get("I2", one)
    Ir = values.get("Ir", one * p.Ir)
    act1, act2 = p.actuation
    return plant.PlantConstants(
        m11=I1 + I2 + m2 * p.l1**2 + p.gr**2 * Ir + Ir,
        m12=I2 - p.gr * Ir,
        m22=I2 + p.gr**2 * Ir,
        h=m2 * p.l1 * r2,
        g1=p.m1 * p.g * r1 + m2 * p.g * p.l1,
        g2=m2 * p.g * r2,
        b1=values.get("b1", one * p.b1),
        b2=values.get("b2", one * p.b2),
        cf1=values.get("cf1", one * p.cf1),
        cf2=values.get("cf2", one * p.cf2),
        act1=act1,
        act2=act2,
        l1=p.l1,
        l2=p.l2,
        m1gr1=p.m1 * p.g * r1,
        m2g=m2 * p.g,
        m2gl1=m2 * p.g * p.l1,
        r2=r2,
    )


def draw(config: dict[str, Any], params: ModelParameters, N: int, H: int, Ts: float, gen: torch.Generator) -> Draw:
    """Per-particle draws for one rollout of N particles over H states. Families that are off draw nothing (the
    generator is left untouched), so with everything off the rollout's random numbers are today's."""
    dt = Ts / SUBSTEPS
    cst = None
    c = config["params"]
    if c["enabled"]:
        factors, values = {}, {}
        for key, (lo, hi) in c["relative"].items():
            on = _active(N, c["probability"], gen)
            factors[key] = torch.where(on, _uniform(N, lo, hi, gen), torch.ones(N, dtype=torch.float64))
        for key, (lo, hi) in c["absolute"].items():
            on = _active(N, c["probability"], gen)
            values[key] = torch.where(on, _uniform(N, lo, hi, gen), torch.full((N,), float(getattr(params, key)), dtype=torch.float64))
        if factors or values:
            cst = particle_constants(params, factors, values)

    def sigma_of(fam: str, key: str) -> torch.Tensor | None:
        s = config[fam]
        if not s["enabled"]:
            return None
        on = _active(N, s["probability"], gen)
        return torch.where(on, _uniform(N, *s[key], gen), torch.zeros(N, dtype=torch.float64))

    vs = sigma_of("velocity_noise", "sigma")
    vz = torch.randn(H - 1, N, 2, generator=gen, dtype=torch.float64) if vs is not None else None
    ts = sigma_of("torque_noise", "sigma")
    tz = torch.randn(H - 1, SUBSTEPS, N, generator=gen, dtype=torch.float64) if ts is not None else None
    k = None
    s = config["responsiveness"]
    if s["enabled"]:
        on = _active(N, s["probability"], gen)
        k = torch.where(on, _uniform(N, *s["k"], gen), torch.ones(N, dtype=torch.float64))
    w = None
    s = config["delay"]
    if s["enabled"]:
        on = _active(N, s["probability"], gen)
        m = torch.where(on, _uniform(N, *s["seconds"], gen), torch.zeros(N, dtype=torch.float64)) / Ts  # in steps
        m = torch.clamp(m, max=2.0)
        w0 = torch.clamp(1.0 - m, min=0.0)
        w2 = torch.clamp(m - 1.0, min=0.0)
        w = torch.stack([w0, 1.0 - w0 - w2, w2], 1)
    pulse = None
    s = config["pulses"]
    if s["enabled"]:
        on = _active(N, s["probability"], gen)
        span = H * Ts
        mu = _uniform(N, s["centre"][0] * span, s["centre"][1] * span, gen)
        sg = _uniform(N, *s["sigma"], gen)
        lo, hi = s["amplitude"]
        a = _uniform(N, -(hi - lo), hi - lo, gen)
        a = (a + lo * torch.sign(a)) * on.to(torch.float64)
        t = (torch.arange((H - 1) * SUBSTEPS, dtype=torch.float64) * dt).reshape(H - 1, SUBSTEPS, 1)
        pulse = a * torch.exp(-((t - mu) ** 2) / (2.0 * sg**2))
    return Draw(cst, vs, vz, ts, tz, k, w, pulse)


def start_states(
    config: dict[str, Any], x0: torch.Tensor, x0_var: float, N: int, gen: torch.Generator, along: torch.Tensor | None
) -> torch.Tensor:
    """Initial particles [N, 4]: x0 + N(0, x0_var I) (today's draw, first), then the first ``top`` fraction replaced
    by goal + noise and the next ``along`` fraction by states of the last real trial (``along`` [K, 4]) + noise."""
    dt = x0.dtype
    x = x0[None, :] + math.sqrt(x0_var) * torch.randn(N, 4, generator=gen, dtype=dt)
    st = config["starts"]
    n_top = round(st["top"] * N)
    n_along = round(st["along"] * N) if along is not None and len(along) else 0
    if n_top == 0 and n_along == 0:
        return x
    parts = []
    if n_top:
        goal = torch.tensor([math.pi, 0.0, 0.0, 0.0], dtype=dt)
        parts.append(goal + torch.tensor(st["top_sigma"], dtype=dt) * torch.randn(n_top, 4, generator=gen, dtype=dt))
    if n_along:
        idx = torch.randint(0, len(along), (n_along,), generator=gen)
        parts.append(along[idx] + torch.tensor(st["along_sigma"], dtype=dt) * torch.randn(n_along, 4, generator=gen, dtype=dt))
    return torch.cat([*parts, x[n_top + n_along :]], 0)
