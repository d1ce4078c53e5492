"""The rotor node's virtual tip-timing rig: every simulated step's blade motion in, the
revolutions it completes out as /tip_timing/once_per_rev, /toa and /deflection messages (the
bytes a run writes to its MCAP, telemetry.mcap_writer.tip_timing_messages).

The rig is the rotor file's ``[tip_timing]``, its probes replaced by the node's
``tip_timing_probes`` (start-up only).  Its clock is the node's simulated seconds, at the rig's
scales (tiptiming.config.rig_scales: a rotor without [scales] runs at a 5 cm chord and 400 m/s,
a revolution 5.7 ms at k = 1 and per_rev 7.3).  A jump of the motion (reset, kick, re-plan)
restarts the rotor at that instant: the revolution in progress is dropped and the next index
skipped, so a consumer sees the gap.
"""
from detune_sim.telemetry.mcap_writer import (TIP_TIMING_CHANNEL_METADATA, TIP_TIMING_TOPICS,
                                              blade_names, channel_metadata,
                                              tip_timing_messages, tip_timing_metadata)
from detune_sim.telemetry.ros2_schemas import tip_timing_layout
from detune_sim.tiptiming.config import with_probes
from detune_sim.tiptiming.probes import MotionStream, Synthesizer, TipSection
from detune_sim.tiptiming.rig import Rig

PROBES_HELP = ("tip timing: probe casing angles in deg, e.g. '0,37,95,162' (the rest from the "
               "rotor file's [tip_timing], else the defaults); empty: the rotor file's "
               "[tip_timing], if any; start-up only")


def rig_config(rotor, probes: str):
    """The node's TipTimingConfig (None: no tip timing) from its rotor and tip_timing_probes."""
    if probes.strip():
        return with_probes(rotor.tip_timing, probes, "tip_timing_probes")
    return rotor.tip_timing


def channels() -> list:
    """[(topic, schema, channel metadata)] of the tip-timing topics (the live Foxglove view)."""
    return [(name, topic.schema, channel_metadata(topic, "", TIP_TIMING_CHANNEL_METADATA[name]))
            for name, topic in TIP_TIMING_TOPICS.items()]


class NodeTipTiming:
    """config: the rig; rotor: the node's rotor (its cascade's tip section; a bending-torsion
    rotor's plunge is seen too); k: the operating reduced frequency; scales: the node's (rig)
    scales.  BadInput at construction if the probes cannot resolve the nodal diameter."""

    def __init__(self, config, rotor, k: float, scales):
        self.rig = Rig.of(config, k, scales.seconds_per_tau)
        self.rig.layout()
        self.section = TipSection.from_cascade(rotor.cascade, scales.chord_m)
        self.n_blades = rotor.n_blades
        self.bending = rotor.dofs != 1          # the probes see the plunge too
        self.layout = tip_timing_layout(config.probes_deg, blade_names(self.n_blades))
        self.stream = None
        self.next_revolution = 0
        self.failure = None                 # the last synthesis error (twist beyond its range)

    def restart(self, t_s: float, angle, rate_rad_s, plunge=None, plunge_rate=None) -> None:
        """The rotor starts turning at t_s (s) with the blades at angle (rad), rate (rad/s)
        [and, bending-torsion, plunge (h/c) and its rate (1/s); None: at rest]; the revolution
        in progress, if any, is dropped (its index skipped)."""
        if self.stream is not None:
            self.next_revolution = self.stream.synth.next + 1
        synth = Synthesizer(self.section, self.rig.config, self.n_blades,
                            self.rig.omega_0_rad_s, t_s, self.next_revolution,
                            plunge=self.bending)
        self.stream = MotionStream(synth)
        rest = [0.0] * self.n_blades
        extra = () if not self.bending else (
            [rest if plunge is None else plunge], [rest if plunge_rate is None else plunge_rate])
        self.stream.feed([t_s], [angle], [rate_rad_s], *extra)

    def feed(self, t0_s: float, block) -> list:
        """One published sample's steps (LiveRotor.advance(every_step=True): tau from t0_s,
        velocity rad/s, bending h/c and 1/s) -> [(topic, t_ns, CDR bytes)] of the revolutions
        they complete.  A twist or plunge beyond the probes' range (tiptiming.probes.MAX_ALPHA,
        MAX_PLUNGE) drops the block; the rotor restarts after it (``failure`` says why)."""
        time_s = t0_s + block.tau * self.rig.seconds_per_tau
        plunge = () if not self.bending else (block.bending, block.bending_velocity)
        try:
            data = self.stream.feed(time_s, block.angle, block.velocity, *plunge)
        except ValueError as exc:
            self.failure = str(exc)
            self.restart(float(time_s[-1]), block.angle[-1], block.velocity[-1],
                         *(p[-1] for p in plunge))
            return []
        if data is None:
            return []
        self.failure = None
        return tip_timing_messages(self.layout, data.once_per_rev_s, data.toa_s,
                                   data.deflection_um, data.first_revolution)

    @property
    def metadata(self) -> dict:
        """The rig's description (as in a run's MCAP and /rotor_config): probes, omega_0, ..."""
        return tip_timing_metadata(self.stream.synth.empty())
