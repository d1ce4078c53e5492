"""A run's virtual tip-timing rig (TipTimingSink): the blade motion of each block in, the
revolutions it completes out to the run's MCAP and live view as it arrives, and at the end the
identification from the probe data alone (what ``detune-sim btt analyse`` says of the MCAP).
A bending-torsion run's blocks carry the plunge h (h/c, 1/s) too: the probes see both motions
(tiptiming.probes.TipSection.displacement), and the identified term's model mode says how much
of its tip deflection is bending (``tip_bending_share``).

Memory: the motion the next revolution still needs (tiptiming.probes.MotionStream: about one
revolution and one block), and the first analysis.MAX_REVOLUTIONS revolutions for the final
identification (77 kB per 100 revolutions of 4 probes and 12 blades).
"""
from dataclasses import replace

import numpy as np

from ..errors import BadInput, ComputationFailed
from ..telemetry.mcap_writer import tip_timing_metadata
from ..tiptiming.analysis import MAX_REVOLUTIONS, analyse, model_mode
from ..tiptiming.probes import MotionStream, Synthesizer, TipSection, TipTimingData
from ..tiptiming.rig import Rig


class TipTimingSink:
    """rig: the probes and the rotor speed (tiptiming.rig.Rig); section: the blade tip;
    seed: the noise's seed when the rig has none (the run's); bending: the blocks carry a
    plunge (a bending-torsion rotor).  ``outputs``: sinks with a ``tip_timing(TipTimingData)``
    method (the MCAP, the live view), set by ``Sinks``; ``shapes``: the model's (2N, M) mode
    shapes of a bending-torsion run (set by run_start), for the tip-deflection split."""

    path = None
    bytes = 0

    def __init__(self, rig: Rig, section: TipSection, n_blades: int, seed=None,
                 bending: bool = False):
        config = rig.config if rig.config.seed is not None or seed is None else \
            replace(rig.config, seed=int(seed))
        self.rig = replace(rig, config=config)
        self.section, self.bending, self.shapes = section, bool(bending), None
        self.synth = Synthesizer(section, config, n_blades, rig.omega_0_rad_s, 0.0,
                                 plunge=self.bending)
        self.stream = MotionStream(self.synth)
        self.outputs = []
        self.kept, self.kept_revolutions = [], 0
        self.stopped = None             # why the synthesis stopped early
        self.eig, self.period = None, 1

    @property
    def metadata(self) -> dict:
        """The rig's description for the MCAP's metadata and the live view."""
        return tip_timing_metadata(self.synth.empty())

    def start(self, run):
        self.eig, self.period = run.eig, int(run.params.get("period", 1))

    def states(self, b) -> None:
        if self.stopped is not None:
            return
        plunge = () if not self.bending else (b.bending, b.bending_velocity)
        try:
            data = self.stream.feed(b.time_s, b.angle, b.velocity, *plunge)
        except BadInput as exc:          # a twist or plunge the probes' geometry does not hold
            self.stopped = (f"tip timing stopped at revolution {self.synth.next} "
                            f"(t = {b.time_s[-1]:.6g} s): {exc}")
            return
        if data is None:
            return
        for out in self.outputs:
            out.tip_timing(data)
        if self.kept_revolutions < MAX_REVOLUTIONS:
            self.kept.append(replace(data.head(MAX_REVOLUTIONS - self.kept_revolutions),
                                     exact_um=None))
            self.kept_revolutions += self.kept[-1].revolutions

    def identified(self, *window):
        pass

    def flush(self):
        pass

    def finish(self, end):
        pass

    def close(self):
        pass

    @property
    def revolutions(self) -> int:
        """Revolutions synthesised (and written)."""
        return self.synth.next

    def analyse(self) -> tuple:
        """(JSON of the identification from the probes alone: btt analyse's, with the rig and
        the model's mode the least-stable term is; warnings)."""
        warnings = [self.stopped] if self.stopped else []
        out = {"rig": self.rig.describe(), "revolutions_written": self.revolutions}
        try:
            result = analyse(TipTimingData.join(self.kept))
        except (BadInput, ComputationFailed) as exc:
            warnings.append(f"tip timing: no identification ({exc})")
            return {**out, "error": str(exc)}, warnings
        out.update(result.as_json())
        warnings += [f"tip timing: {w}" for w in result.warnings]
        if result.least_stable is not None and self.eig is not None:
            labels, damping, frequency = self.eig
            i, held = model_mode(result.least_stable, labels, damping, frequency, self.period)
            least = int(np.argmax(damping))
            out["model_mode"] = {"label": labels[i], "damping_eig": float(damping[i]),
                                 "frequency_eig": float(frequency[i]), "phase_matches": held,
                                 "least_stable_eig": labels[least],
                                 "least_stable_right": bool(held and i == least)}
            if self.shapes is not None:
                share = tip_bending_share(self.section, self.rig.config.station,
                                          np.asarray(self.shapes)[:, i])
                out["model_mode"]["tip_bending_share"] = share
                if share > 0.5:
                    warnings.append(
                        f"tip timing: the identified term is model mode {labels[i]}, whose tip "
                        f"deflection at the probes is {100 * share:.0f} % bending (plunge): the "
                        "probes see mostly the bending motion")
        return out, warnings


def tip_bending_share(section: TipSection, station: float, shape) -> float:
    """Fraction of a bending-torsion mode's tip deflection at chord station ``station`` that is
    plunge: sum |u_h|^2 / (sum |u_h|^2 + sum |u_alpha|^2) over the blades, u_h = -h c / cos(xi)
    and u_alpha = (s - x0) c alpha / cos(xi) (the probes' linear view, shape (h_0..h_(N-1),
    alpha_0..alpha_(N-1)) on the chord and in rad)."""
    shape = np.asarray(shape)
    n = shape.size // 2
    _, du_da, du_dh = section.displacement(station, 0.0, 0.0)
    plunge = float(np.sum(np.abs(du_dh * shape[:n]) ** 2))
    twist = float(np.sum(np.abs(du_da * shape[n:]) ** 2))
    return plunge / (plunge + twist) if plunge + twist > 0 else 0.0
