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


def _range(value: Any, where: str, lo_min: float | None = None) -> tuple[float, float]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value)):
        raise RandomiseConfigError(f"{where}: expected a range [lo, hi], got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo or (lo_min is not None and lo < lo_min):
        raise RandomiseConfigError(f"{where}: bad range [{lo}, {hi}]")
    return lo, hi


def _prob(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
        raise RandomiseConfigError(f"{where}: expected a probability in [0, 1], got {value!r}")
    return float(value)


def validate_config(raw: Any, source: str = "robust.yml") -> dict[str, Any]:
    """Check every key and range; returns a normalised dict. Raises :class:`RandomiseConfigError` (one line)."""
    if not isinstance(raw, dict):
        raise RandomiseConfigError(f"{source}: expected a mapping at the top level")
    known = set(FAMILIES) | {"starts", "cost"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise RandomiseConfigError(f"{source}: unknown key(s) {', '.join(unknown)} (valid: {', '.join(sorted(known))})")
    out: dict[str, Any] = {}
    fam_keys = {
        "params": {"enabled", "probability", "relative", "absolute"},
        "velocity_noise": {"enabled", "probability", "sigma"},
        "torque_noise": {"enabled", "probability", "sigma"},
        "responsiveness": {"enabled", "probability", "k"},
        "delay": {"enabled", "probability", "seconds"},
        "pulses": {"enabled", "probability", "amplitude", "sigma", "centre"},
    }
    for fam in FAMILIES:
        sec = raw.get(fam) or {"enabled": False}
        if not isinstance(sec, dict):
            raise RandomiseConfigError(f"{source}: {fam} must be a mapping")
        bad = sorted(set(sec) - fam_keys[fam])
        if bad:
            raise RandomiseConfigError(f"{source}: {fam}: unknown key(s) {', '.join(bad)}")
        enabled = sec.get("enabled", False)
        if not isinstance(enabled, bool):
            raise RandomiseConfigError(f"{source}: {fam}.enabled must be true or false")
        s: dict[str, Any] = {"enabled": enabled, "probability": _prob(sec.get("probability", 1.0), f"{source}: {fam}.probability")}
        if fam == "params":
            rel = sec.get("relative") or {}
            ab = sec.get("absolute") or {}
            for name, table, keys in (("relative", rel, REL_KEYS), ("absolute", ab, ABS_KEYS)):
                if not isinstance(table, dict) or sorted(set(table) - set(keys)):
                    raise RandomiseConfigError(f"{source}: params.{name} keys must be among {', '.join(keys)}")
            s["relative"] = {k: _range(v, f"{source}: params.relative.{k}", 0.01) for k, v in rel.items()}
            s["absolute"] = {k: _range(v, f"{source}: params.absolute.{k}") for k, v in ab.items()}
            if "Ir" in s["absolute"] and s["absolute"]["Ir"][0] < 0:
                raise RandomiseConfigError(f"{source}: params.absolute.Ir must be >= 0")
        elif fam in ("velocity_noise", "torque_noise"):
            s["sigma"] = _range(sec.get("sigma", [0.0, 0.0]), f"{source}: {fam}.sigma", 0.0)
        elif fam == "responsiveness":
            s["k"] = _range(sec.get("k", [1.0, 1.0]), f"{source}: responsiveness.k", 0.0)
        elif fam == "delay":
            s["seconds"] = _range(sec.get("seconds", [0.0, 0.0]), f"{source}: delay.seconds", 0.0)
            if s["seconds"][1] > 0.04 + 1e-12:
                raise RandomiseConfigError(f"{source}: delay.seconds: at most 0.04 s (2 particle steps)")
        else:
            s["amplitude"] = _range(sec.get("amplitude", [0.5, 5.0]), f"{source}: pulses.amplitude", 0.0)
            s["sigma"] = _range(sec.get("sigma", [0.05, 0.1]), f"{source}: pulses.sigma", 1e-6)
            s["centre"] = _range(sec.get("centre", [0.0, 1.0]), f"{source}: pulses.centre", 0.0)
        out[fam] = s
    st = raw.get("starts") or {}
    bad = sorted(set(st) - {"top", "top_sigma", "along", "along_sigma"})
    if bad:
        raise RandomiseConfigError(f"{source}: starts: unknown key(s) {', '.join(bad)}")
    starts = {
        "top": _prob(st.get("top", 0.0), f"{source}: starts.top"),
        "along": _prob(st.get("along", 0.0), f"{source}: starts.along"),
    }
    for key in ("top_sigma", "along_sigma"):
        v = st.get(key, [0.0] * 4)
        if not (isinstance(v, (list, tuple)) and len(v) == 4 and all(isinstance(a, (int, float)) and a >= 0 for a in v)):
            raise RandomiseConfigError(f"{source}: starts.{key} must be 4 non-negative numbers")
        starts[key] = [float(a) for a in v]
    if starts["top"] + starts["along"] > 1.0:
        raise RandomiseConfigError(f"{source}: starts.top + starts.along must be at most 1")
    out["starts"] = starts
    cost = raw.get("cost") or {}
    bad = sorted(set(cost) - set(COST_TERMS))
    if bad:
        raise RandomiseConfigError(f"{source}: cost: unknown key(s) {', '.join(bad)} (valid: {', '.join(COST_TERMS)})")
    out["cost"] = {}
    for k in COST_TERMS:
        v = cost.get(k, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise RandomiseConfigError(f"{source}: cost.{k} must be a non-negative number, got {v!r}")
        out["cost"][k] = float(v)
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
