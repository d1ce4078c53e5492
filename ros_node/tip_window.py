"""The monitor's tip-timing input: /tip_timing/once_per_rev, /toa and /deflection messages
assembled into the last consecutive revolutions (RevolutionWindow), and the verdict of their
identification as a DiagnosticStatus (``tip_timing_status``).

ROS hands a subscriber the message without its stamp (Float64MultiArray has no header), so the
three messages of a revolution are paired by their order on each topic (the rotor node and a
replay publish them together, reliably) and checked against each other: the arrival times must
lie in the revolution's pulses.  The window restarts at a gap (an index skipped, a pulse that
does not continue the last, another layout, a pairing that does not check): the identification
needs consecutive revolutions of one rig.
"""
from collections import deque

import numpy as np

from detune_sim.telemetry.mcap_writer import (TIP_TIMING_TOPICS, TOPIC_TT_DEFLECTION,
                                              TOPIC_TT_ONCE_PER_REV, TOPIC_TT_TOA,
                                              DampingThresholds)
from detune_sim.telemetry.ros2_schemas import (ERROR, OK, STALE, WARN, DiagnosticStatus,
                                               tip_timing_labels)
from detune_sim.tiptiming.probes import TipTimingData

PENDING = 1000               # messages of one topic waiting for the others, at most


class RevolutionWindow:
    """The last ``size`` consecutive complete revolutions."""

    def __init__(self, size: int):
        self.size = int(size)
        self.revs = deque(maxlen=self.size)     # (index, start s, end s, toa (P, N), x (P, N))
        self.pending = {t: deque(maxlen=PENDING) for t in TIP_TIMING_TOPICS}
        self.layout = None                      # (probe angles, blade names)
        self.added = 0                          # revolutions added since start
        self.restarts = 0                       # gaps and pairings that did not check

    def add(self, topic: str, msg) -> None:
        """One tip-timing message (std_msgs Float64MultiArray) of ``topic``."""
        self.pending[topic].append(msg)
        while all(self.pending.values()):
            self._complete({t: q.popleft() for t, q in self.pending.items()})

    def _complete(self, parts) -> None:
        opr = np.asarray(parts[TOPIC_TT_ONCE_PER_REV].data, dtype=float)
        toa, x = parts[TOPIC_TT_TOA], parts[TOPIC_TT_DEFLECTION]
        labels = [d.label for d in toa.layout.dim]
        try:
            probes, names = tip_timing_labels(labels)
        except ValueError:
            return self._restart()
        shape = (len(probes), len(names))
        times = np.asarray(toa.data, dtype=float)
        inside = times[np.isfinite(times)]
        if (labels != [d.label for d in x.layout.dim] or opr.size != 3
                or times.size != shape[0] * shape[1] or len(x.data) != times.size
                or inside.size == 0 or not opr[0] <= np.median(inside) <= opr[1]):
            return self._restart()
        index, start, end = int(opr[2]), float(opr[0]), float(opr[1])
        last = self.revs[-1] if self.revs else None
        if (last is None or (probes, names) != self.layout or index != last[0] + 1
                or abs(start - last[2]) > 1e-9 * max(1.0, abs(start))):
            self.revs.clear()
            self.layout = (probes, names)
        self.revs.append((index, start, end, times.reshape(shape),
                          np.asarray(x.data, dtype=float).reshape(shape)))
        self.added += 1

    def _restart(self) -> None:
        """A pairing that does not check: what is pending and the window go."""
        for q in self.pending.values():
            q.clear()
        self.revs.clear()
        self.restarts += 1

    def data(self, omega_0_rad_s: float, meta: dict) -> TipTimingData:
        """The window as TipTimingData (omega_0: the blades' reference frequency, rad/s)."""
        revs = list(self.revs)
        probes, names = self.layout
        return TipTimingData(np.asarray(probes), len(names),
                             np.array([r[1] for r in revs] + [revs[-1][2]]),
                             np.stack([r[3] for r in revs]), np.stack([r[4] for r in revs]),
                             float(omega_0_rad_s), float(meta.get("radius_m", 0.3)),
                             float(meta.get("reference_rad", 0.0)), dict(meta),
                             first_revolution=revs[0][0])


def tip_timing_status(result, hardware_id: str, thresholds: DampingThresholds,
                      extra=()) -> DiagnosticStatus:
    """The verdict of a tiptiming.analysis.TipTimingResult: ERROR past the flutter boundary
    (d > 0 by 3 standard errors), WARN when the least-stable d is within warn_margin of it or
    cannot be told from 0, OK when stable with margin; STALE without a mode."""
    name = f"{hardware_id}: modal damping (tip timing)"
    common = (("revolutions", str(result.revolutions)),
              ("probes_deg", ",".join(f"{a:g}" for a in result.probes_deg)),
              ("layout_margin", f"{result.layout_margin:.4g}"),
              ("noise_um", f"{result.noise_um:.4g}"), *extra)
    least = result.least_stable
    if least is None:
        return DiagnosticStatus(STALE, name, f"no estimate: {result.reason}", hardware_id, common)
    if result.stable is False:
        level, verdict = ERROR, "UNSTABLE (flutter)"
    elif result.stable is None:
        level, verdict = WARN, "undetermined"
    else:
        level = thresholds.level(least.damping)
        verdict = "stable" if level == OK else "low damping margin"
    values = (("least_damping", f"{least.damping:.6g}"),
              ("least_damping_std", f"{least.damping_std:.3g}"),
              ("least_damped_ibpa_deg", f"{least.ibpa_deg:.6g}"),
              ("least_damped_nodal_diameter", str(least.nodal_diameter)),
              ("least_damped_frequency", f"{least.frequency:.6g}"),
              ("verdict", result.reason), *common,
              *((f"damping[sigma={m.ibpa_deg:+.4g}@{m.frequency:.4f}]", f"{m.damping:.6g}")
                for m in result.modes if not m.harmonic))
    return DiagnosticStatus(level, name, f"{verdict}: d = {least.damping:+.4g} +- "
                            f"{least.damping_std:.2g} (ibpa {least.ibpa_deg:+.4g} deg, "
                            f"{least.frequency:.5g} omega_0)", hardware_id, values)
