"""Initial conditions and external moments for the time-domain rotor (tau = U t / c units).

Angles in rad (positive leading edge up), rates d alpha / d tau in rad per unit tau, external
moments as C_M on 1/2 rho U^2 c^2 (the aerodynamic normalisation), kicks as moment impulses
int C_M dtau.  Blade n of a travelling wave sigma moves as cos(omega t + n sigma) (sigma > 0
forward, see conventions).
"""
from __future__ import annotations   # numpy.random only when a generator is used

from dataclasses import dataclass

import numpy as np

from ..checks import blade_index, finite, non_negative, positive

EXCITATIONS = ("pluck", "wave", "random", "kick", "noise", "eo")   # what `detune-sim run` offers


@dataclass(frozen=True)
class BladeState:
    """Blade angles (rad) and rates (rad per unit tau), (N,) each; aerodynamic lags at rest.
    bending, bending_rate: h on the chord and its rate per unit tau (N,) of a bending-torsion
    rotor (None: at rest)."""

    angle: np.ndarray
    rate: np.ndarray
    bending: np.ndarray | None = None
    bending_rate: np.ndarray | None = None

    def __post_init__(self):
        for name in ("angle", "rate", "bending", "bending_rate"):
            if getattr(self, name) is None:
                continue
            a = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if a.ndim != 1 or not np.all(np.isfinite(a)):
                raise ValueError(f"initial {name} must be a finite 1-D array, got {a!r}")
            object.__setattr__(self, name, a)
        for name in ("rate", "bending", "bending_rate"):
            value = getattr(self, name)
            if value is not None and value.size != self.angle.size:
                raise ValueError(f"initial angle has {self.angle.size} blades, {name} "
                                 f"{value.size}")

    @property
    def n_blades(self) -> int:
        return self.angle.size

    @property
    def has_bending(self) -> bool:
        return self.bending is not None or self.bending_rate is not None

    @property
    def bending_or_zero(self) -> np.ndarray:
        return np.zeros(self.n_blades) if self.bending is None else self.bending

    @property
    def bending_rate_or_zero(self) -> np.ndarray:
        return np.zeros(self.n_blades) if self.bending_rate is None else self.bending_rate


def pluck(n_blades: int, blade: int, amplitude: float, bending: float | None = None) -> BladeState:
    """Blade `blade` displaced by `amplitude` rad (and, for a bending-torsion rotor, by `bending`
    h/c) and released from rest (excites every wave)."""
    angle = np.zeros(n_blades)
    j = blade_index(blade, n_blades)
    angle[j] = finite("amplitude", amplitude)
    if bending is None:
        return BladeState(angle, np.zeros(n_blades))
    h = np.zeros(n_blades)
    h[j] = finite("bending", bending)
    return BladeState(angle, np.zeros(n_blades), h)


def travelling_wave(n_blades: int, sigma_deg: float, amplitude: float, k_ref: float,
                    bending: bool = False) -> BladeState:
    """alpha_n = amplitude cos(k_ref tau + n sigma) at tau = 0 (angles and rates); bending (a
    bending-torsion rotor): h_n/c the same wave (h/c = rad, as pluck)."""
    phase = np.deg2rad(finite("sigma_deg", sigma_deg)) * np.arange(n_blades)
    a = finite("amplitude", amplitude)
    angle, rate = a * np.cos(phase), -a * positive("k_ref", k_ref) * np.sin(phase)
    return BladeState(angle, rate, angle.copy(), rate.copy()) if bending else \
        BladeState(angle, rate)


def random_state(n_blades: int, amplitude: float, seed: int | None = None,
                 k_ref: float = 1.0, bending: bool = False) -> BladeState:
    """Independent normal angles (std amplitude, rad) and rates (std amplitude k_ref), seeded;
    bending: then h/c and its rate drawn the same way (the angles and rates are those of the
    torsion-only draw with the same seed)."""
    rng = np.random.default_rng(seed)
    a = finite("amplitude", amplitude)
    w = positive("k_ref", k_ref)
    angle, rate = a * rng.standard_normal(n_blades), a * w * rng.standard_normal(n_blades)
    if not bending:
        return BladeState(angle, rate)
    return BladeState(angle, rate, a * rng.standard_normal(n_blades),
                      a * w * rng.standard_normal(n_blades))


@dataclass(frozen=True)
class Kick:
    """Impulsive moment int C_M dtau = amplitude on one blade at time tau (rounded to a step)."""

    tau: float
    blade: int
    amplitude: float


@dataclass(frozen=True)
class EngineOrderForcing:
    """Moment C_M = amplitude cos(frequency k_ref tau + n sigma_EO) on blade n.

    A pattern fixed in the absolute frame with `engine_order` lobes, seen by blades numbered
    against the rotation, gives sigma_EO = -2 pi EO / N (a backward wave); frequency is
    omega / omega_0 (EO times the shaft speed over the reference blade frequency).
    """

    engine_order: int
    amplitude: float
    frequency: float = 1.0

    def __post_init__(self):
        if int(self.engine_order) != self.engine_order:
            raise ValueError(f"engine_order must be an integer, got {self.engine_order}")
        finite("amplitude", self.amplitude)
        positive("forcing frequency (omega/omega_0)", self.frequency)

    def ibpa(self, n_blades: int) -> float:
        return -2.0 * np.pi * self.engine_order / n_blades

    def moment(self, tau: np.ndarray, n_blades: int, k_ref: float) -> np.ndarray:
        """(len(tau), N) moments at times tau."""
        phase = self.ibpa(n_blades) * np.arange(n_blades)
        return self.amplitude * np.cos(self.frequency * k_ref * np.asarray(tau)[:, None] + phase)


def white_noise(rng: np.random.Generator, n_steps: int, n_blades: int, intensity: float,
                dt_tau: float) -> np.ndarray:
    """Held moments (n_steps, N) of variance intensity/dt: white noise of two-sided intensity S,
    E[w(tau) w(tau')] = S delta(tau - tau') per blade (C_M^2 tau), independent blades."""
    non_negative("noise_intensity", intensity)
    return np.sqrt(intensity / dt_tau) * rng.standard_normal((n_steps, n_blades))
