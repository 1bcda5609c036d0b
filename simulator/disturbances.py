"""The benchmark's disturbances as small composable objects (spec: benchmark.md B.2, B.5, B.6).

A run's disturbances are bundled in :class:`Disturbances`; the simulator turns a batch of them into arrays and
applies them in the reference's step order (delay -> measurement noise -> controller -> responsiveness -> torque
noise -> clip -> pulses). Random draws come from the run's own ``numpy.random.Generator`` (see
:func:`draw_noise`), never from global state. A changed plant for a run is simply that run's ``ModelParameters``.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np


@dataclasses.dataclass(frozen=True)
class MeasurementNoise:
    """Gaussian noise on the measured state: ``vel`` = sigma on both velocities, ``posvel`` = on all four."""

    sigma: float
    mode: Literal["vel", "posvel"] = "vel"

    def sigmas(self) -> np.ndarray:
        """Per-component standard deviations [rad, rad, rad/s, rad/s], shape (4,)."""
        if self.mode == "vel":
            return np.array([0.0, 0.0, self.sigma, self.sigma])
        if self.mode == "posvel":
            return np.full(4, float(self.sigma))
        raise ValueError(f"measurement noise mode must be 'vel' or 'posvel', got {self.mode!r}")


@dataclasses.dataclass(frozen=True)
class TorqueNoise:
    """Gaussian noise on the applied torque [Nm], only on actuated joints (torque limit != 0)."""

    sigma: float

    def sigmas(self, torque_limit: tuple[float, float]) -> np.ndarray:
        return np.array([self.sigma if tl != 0.0 else 0.0 for tl in torque_limit])


@dataclasses.dataclass(frozen=True)
class Responsiveness:
    """First-order motor response: applied = last + k (commanded - last), ``last`` the previous applied torque."""

    k: float = 1.0


@dataclasses.dataclass(frozen=True)
class Delay:
    """Measurement delay [s]; ``posvel`` delays the whole state, ``vel`` only the velocities.
    The delayed state is the true state ``int(delay / dt)`` steps back (x0 before that many steps exist)."""

    seconds: float
    mode: Literal["posvel", "vel"] = "posvel"

    def steps(self, dt: float) -> int:
        return int(self.seconds / dt)


@dataclasses.dataclass(frozen=True)
class TorquePulses:
    """An external torque added after clipping, per joint and step: ``profile[j, int(t / dt)]`` [Nm], shape (2, L).
    It is recorded in U for both joints; it acts physically only through the plant's actuation matrix B."""

    profile: np.ndarray

    def __post_init__(self) -> None:
        profile = np.asarray(self.profile, dtype=float)
        if profile.ndim != 2 or profile.shape[0] != 2:
            raise ValueError(f"pulse profile must have shape (2, L), got {profile.shape}")
        object.__setattr__(self, "profile", profile)


def gaussian_pulses(
    rng: np.random.Generator,
    t_max: float = 10.0,
    dt: float = 0.002,
    n_per_joint: int = 3,
    min_t_dist: float = 1.0,
    sigma: tuple[float, float] = (0.05, 0.1),
    amplitude: tuple[float, float] = (0.5, 5.0),
) -> TorquePulses:
    """Random gaussian torque pulses with the reference generator's distribution (benchmark.md B.6).

    2 n_per_joint pulse centres spaced at least ``min_t_dist`` apart (sequential uniform wiggles), shuffled and split
    between the joints; widths uniform in ``sigma``; amplitudes with |a| uniform in ``amplitude`` and a random sign.
    p_j(t) = sum_i a_ji exp(-(t - mu_ji)^2 / (2 sigma_ji^2)) on t = arange(0, t_max, dt).
    """
    n = 2 * n_per_joint
    wiggle = (t_max - (n + 1) * min_t_dist) / n
    mu = np.empty(n)
    last = 0.0
    for i in range(n):
        last = last + min_t_dist + rng.random() * wiggle
        mu[i] = last
    rng.shuffle(mu)
    mu = mu.reshape(2, n_per_joint)
    sig = sigma[0] + rng.random((2, n_per_joint)) * (sigma[1] - sigma[0])
    span = amplitude[1] - amplitude[0]
    amp = rng.uniform(-span, span, size=(2, n_per_joint))
    amp += amplitude[0] * np.sign(amp)
    t = np.arange(0.0, t_max, dt)
    profile = np.sum(amp[:, :, None] * np.exp(-((t[None, None, :] - mu[:, :, None]) ** 2) / (2.0 * sig[:, :, None] ** 2)), axis=1)
    return TorquePulses(profile)


@dataclasses.dataclass(frozen=True)
class Disturbances:
    """Everything that perturbs one run; ``None`` means absent (the nominal benchmark)."""

    measurement_noise: MeasurementNoise | None = None
    torque_noise: TorqueNoise | None = None
    responsiveness: Responsiveness | None = None
    delay: Delay | None = None
    pulses: TorquePulses | None = None


NOMINAL = Disturbances()


def draw_noise(rng: np.random.Generator | None, n_steps: int, meas: bool, torque: bool) -> tuple:
    """Standard-normal draws for one run, in a fixed order: measurement (n_steps, 4), then torque (n_steps, 2).
    Only the streams that are used are drawn; ``None`` for the others."""
    if (meas or torque) and rng is None:
        raise ValueError("a run with noise needs a numpy.random.Generator")
    zm = rng.standard_normal((n_steps, 4)) if meas else None
    zu = rng.standard_normal((n_steps, 2)) if torque else None
    return zm, zu
