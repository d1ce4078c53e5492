"""A tip-timing rig on one rotor and operating point: the rotor speed, the revolution's length,
and the checks a run passes before any work.

The rotor speed is set by ``per_rev`` (omega_0 / Omega, the reference blade frequency in cycles
per revolution: a revolution is ``2 pi per_rev / k`` tau whatever the scales) or ``rev_per_s``
(revolutions per second of the run's time, which ``[scales]`` sets: t = tau c / U).  The
seconds come from the scales (``config.rig_scales``: a rotor without [scales] runs at a 5 cm
chord and 400 m/s), so a revolution lasts 5.7 ms at k = 1 and per_rev = 7.3.
"""
from dataclasses import dataclass

import numpy as np

from ..errors import BadInput
from .analysis import DEFAULT_BAND, MIN_REVOLUTIONS, LayoutCheck, check_layout
from .config import TipTimingConfig

GOOD_REVOLUTIONS = 120      # bench/bench_tiptiming.py: d within 10 % from about here


@dataclass(frozen=True)
class Rig:
    """config: the probes and the rest; omega_0_rad_s: the blades' reference frequency
    (k / seconds_per_tau); seconds_per_tau: c / U (s)."""

    config: TipTimingConfig
    omega_0_rad_s: float
    seconds_per_tau: float

    @classmethod
    def of(cls, config: TipTimingConfig, k_ref: float, seconds_per_tau: float) -> "Rig":
        return cls(config, float(k_ref) / seconds_per_tau, float(seconds_per_tau))

    @property
    def rotor_speed_rad_s(self) -> float:
        """Omega at the start (rad/s)."""
        return self.config.rotor_speed_rad_s(self.omega_0_rad_s)

    @property
    def per_rev(self) -> float:
        """omega_0 / Omega: cycles of the reference frequency per revolution."""
        return self.omega_0_rad_s / self.rotor_speed_rad_s

    @property
    def revolution_s(self) -> float:
        return 2 * np.pi / self.rotor_speed_rad_s

    @property
    def revolution_tau(self) -> float:
        return self.revolution_s / self.seconds_per_tau

    def revolutions(self, duration_tau: float) -> int:
        """Complete revolutions in a run of duration_tau (at the starting speed; a ramp is
        counted by the synthesis)."""
        return int(np.floor(duration_tau / self.revolution_tau * (1 - 1e-12) - 0.01))

    def layout(self, band=DEFAULT_BAND, duration_tau: float = 0.0) -> LayoutCheck:
        """BadInput if the probes cannot resolve the aliasing of omega/omega_0 in band: the
        engine orders band x omega_0 / Omega over the speeds of a run of duration_tau (a ramp
        widens them)."""
        lo, hi = band
        end = 1.0 + self.config.ramp_per_rev * duration_tau / self.revolution_tau
        if end <= 0:
            raise BadInput(f"tip_timing.ramp_per_rev {self.config.ramp_per_rev:g}: the rotor "
                           f"would stop within the run ({duration_tau:g} tau)")
        slow, fast = sorted((self.rotor_speed_rad_s, self.rotor_speed_rad_s * end))
        try:
            return check_layout(self.config.probes_deg, lo * self.omega_0_rad_s / fast,
                                hi * self.omega_0_rad_s / slow)
        except BadInput as exc:
            raise BadInput(f"tip timing: {exc}") from None

    def check(self, duration_tau: float, band=DEFAULT_BAND, what: str = "--duration") -> dict:
        """Everything a run with this rig needs, before any work: the layout resolves the
        nodal diameter and the run is long enough (MIN_REVOLUTIONS); BadInput (one line)
        otherwise.  Returns the description (``describe``) with the revolutions."""
        layout = self.layout(band, duration_tau)
        n = self.revolutions(duration_tau)
        if n < MIN_REVOLUTIONS:
            need = (MIN_REVOLUTIONS + 0.02) * self.revolution_tau
            good = (GOOD_REVOLUTIONS + 0.02) * self.revolution_tau
            raise BadInput(
                f"{what} {duration_tau:g} tau holds {n} revolution(s) of tip timing (one is "
                f"{self.revolution_tau:.4g} tau at {self.per_rev:.4g} omega_0 per revolution): "
                f"at least {MIN_REVOLUTIONS} needed, {what} >= {np.ceil(need):.0f} (d within "
                f"10 % needs ~{GOOD_REVOLUTIONS}: {np.ceil(good):.0f}), or a faster rotor "
                "(a smaller per_rev)")
        return {**self.describe(), "revolutions": n, "layout_margin": layout.margin}

    def describe(self) -> dict:
        c = self.config
        return {"probes_deg": list(c.probes_deg), "station": c.station, "radius_m": c.radius_m,
                "per_rev": self.per_rev, "rev_per_s": 1.0 / self.revolution_s,
                "revolution_s": self.revolution_s, "revolution_tau": self.revolution_tau,
                "omega_0_rad_s": self.omega_0_rad_s, "seconds_per_tau": self.seconds_per_tau,
                "tip_speed_m_s": self.rotor_speed_rad_s * c.radius_m,
                "noise_um": c.noise_um, "noise_us": c.noise_us, "missing": c.missing,
                "ramp_per_rev": c.ramp_per_rev}

    def line(self) -> str:
        """One line for `rotor check` and the run's summary."""
        c = self.config
        noise = " + ".join(x for x in (f"{c.noise_um:g} um" if c.noise_um else "",
                                       f"{c.noise_us:g} us" if c.noise_us else "") if x) \
            or "none"
        return (f"{c.n_probes} probe(s) at {', '.join(f'{a:g}' for a in c.probes_deg)} deg, "
                f"chord station {c.station:g}, radius {c.radius_m:g} m; {self.per_rev:.4g} "
                f"omega_0 per revolution: {1 / self.revolution_s:.4g} rev/s, a revolution "
                f"{_seconds(self.revolution_s)} = {self.revolution_tau:.4g} tau; noise {noise}"
                + (f", {100 * c.missing:g} % missing" if c.missing else "")
                + (f", ramp {c.ramp_per_rev:g} per revolution" if c.ramp_per_rev else ""))


def _seconds(s: float) -> str:
    return f"{s * 1e3:.4g} ms" if s < 1 else f"{s:.4g} s"
