"""detune_monitor: flutter monitoring from blade angles alone, or from tip timing alone.

Run: ``python -m ros_node.monitor_node`` or ``detune-monitor-node``.  With ``source:=
blade_states`` (the default) it subscribes only to /blade_states (live rotor node or a replayed
MCAP log), keeps the last ``window_s`` simulated seconds (by header stamp), and every
``update_period_s`` wall seconds identifies the modal damping on that window
(detune_sim.identify).  With ``source:=tip_timing`` it subscribes only to /tip_timing/once_per_rev,
/toa and /deflection (what a rig's probes give), keeps the last ``window_revolutions``
consecutive revolutions, and identifies frequency, interblade phase and d of each travelling
wave from them (detune_sim.tiptiming.analysis, as ``detune-sim btt analyse``) whenever new
revolutions have come; omega_0 is the rig's from the latched /rotor_config (its "tip_timing"
description, which the rotor node and ``detune-sim replay --ros`` of a run publish), else
k / seconds_per_tau.

Publishes:
  ~/modal_damping  std_msgs/msg/Float64MultiArray, reliable, keep last 10 (/detune_monitor/...):
                   identified d and omega/omega_0 per mode, layout as /modal_damping in the log
  /diagnostics     diagnostic_msgs/msg/DiagnosticArray, reliable, keep last 10, hardware_id
                   detune_sim/monitor: OK, WARN once the least damping is within warn_margin
                   of the flutter boundary (d > -warn_margin), ERROR past it (d >= 0), STALE
                   without a usable window.  Tip timing: ERROR when d > 0 by 3 standard
                   errors, WARN within warn_margin of 0 or when d cannot be told from 0
                   (ros_node.tip_window.tip_timing_status); the least-stable wave's interblade
                   phase, frequency, d and its error in the values
Parameters: DESCRIPTIONS below.
"""
import json
import time
from collections import deque
from dataclasses import dataclass, fields, replace

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from detune_sim.errors import BadInput, ComputationFailed
from detune_sim.identify import ModalBasis, identify_decay, identify_noise
from detune_sim.telemetry.mcap_writer import (FRAME_ID, TIP_TIMING_TOPICS, TOPIC_BLADES,
                                              TOPIC_CONFIG, TOPIC_DIAGNOSTICS,
                                              DampingThresholds, assess_damping)
from detune_sim.telemetry.ros2_schemas import (STALE, DiagnosticStatus, encode_diagnostic_array,
                                               encode_float64_multiarray, modal_layout)
from detune_sim.tiptiming.analysis import MIN_REVOLUTIONS

from .common import LATCHED, SENSOR_QUEUE, STREAM, run, startup_line
from .tip_window import RevolutionWindow, tip_timing_status

NODE_NAME = "detune_monitor"
HARDWARE_ID = "detune_sim/monitor"
MAX_GAP = 1.5             # a stamp step beyond this many sample intervals restarts the window
SILENT_UPDATES = 3        # STALE after this many update periods without /blade_states
METHODS = {"decay": identify_decay, "noise": identify_noise}
SOURCES = ("blade_states", "tip_timing")
TIP_QUEUE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)   # per topic
DESCRIPTIONS = {
    "source": "blade_states (the blade angles) | tip_timing (/tip_timing/* alone, as a rig's "
              "probes give them); start-up only",
    "window_revolutions": f"tip timing: revolutions per identification (>= {MIN_REVOLUTIONS}; "
                          "d within 10 % needs ~120)",
    "k": "reduced frequency k_ref = omega_0 c / U of the monitored rotor (> 0)",
    "seconds_per_tau": "c / U in s (> 0; 1 for the rotor node and the MCAP logs)",
    "window_s": "simulated seconds per identification window (> 0)",
    "update_period_s": "wall-clock seconds between estimates (> 0)",
    "method": "decay (plucks, kicks) | noise (white-noise excitation)",
    "period": "1 | 2: waves coupled by alternate detuning are analysed together with 2",
    "warn_margin": "WARN when the least damping d > -warn_margin (> 0)",
}


@dataclass(frozen=True)
class MonitorParams:
    k: float = 1.0
    seconds_per_tau: float = 1.0
    window_s: float = 400.0
    update_period_s: float = 1.0
    method: str = "decay"
    period: int = 2
    warn_margin: float = DampingThresholds().warn_margin
    source: str = "blade_states"
    window_revolutions: int = 120

    def validate(self) -> "MonitorParams":
        for name in ("k", "seconds_per_tau", "window_s", "update_period_s", "warn_margin"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {'|'.join(METHODS)}, got {self.method!r}")
        if self.period not in (1, 2):
            raise ValueError(f"period must be 1 or 2, got {self.period}")
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {'|'.join(SOURCES)}, got {self.source!r}")
        if self.window_revolutions < MIN_REVOLUTIONS:
            raise ValueError(f"window_revolutions must be >= {MIN_REVOLUTIONS}, got "
                             f"{self.window_revolutions}")
        return self


class MonitorNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self.params = MonitorParams(**{
            f.name: self.declare_parameter(f.name, f.default, ParameterDescriptor(
                description=DESCRIPTIONS[f.name])).value
            for f in fields(MonitorParams)}).validate()
        self.add_on_set_parameters_callback(self._validate)
        self.samples = deque()          # (stamp ns, angles (N,), or (h, alpha) (2N,))
        self.dofs = 1                   # 2: a bending-torsion rotor's joints
        self.received_at = time.monotonic()
        self.pub_damping = self.create_publisher(Float64MultiArray, "~/modal_damping", STREAM)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, STREAM)
        self.timer = self.create_timer(self.params.update_period_s, self._update)
        p = self.params
        if p.source == "tip_timing":
            self._start_tip_timing()
            return
        self.create_subscription(JointState, TOPIC_BLADES, self._on_state, SENSOR_QUEUE)
        startup_line(self, [f"{TOPIC_BLADES} (in, best effort: any publisher)",
                            f"{self.get_fully_qualified_name()}/modal_damping",
                            TOPIC_DIAGNOSTICS],
                     f"{p.method} identification on {p.window_s:g} s windows every "
                     f"{p.update_period_s:g} s (k = {p.k:g}, period {p.period})")

    # ------------------------------------------------------------------ tip timing

    def _start_tip_timing(self) -> None:
        p = self.params
        self.revolutions = RevolutionWindow(p.window_revolutions)
        self.rig = {}                   # /rotor_config's "tip_timing" description
        self.analysed = -1              # revolutions added when last analysed
        self.tip_status, self.tip_stamp = None, 0   # the last status and its revolution's end
        for topic in TIP_TIMING_TOPICS:
            self.create_subscription(Float64MultiArray, topic,
                                     lambda msg, topic=topic: self._on_tip(topic, msg),
                                     TIP_QUEUE)
        self.create_subscription(String, TOPIC_CONFIG, self._on_config, LATCHED)
        startup_line(self, [f"{', '.join(TIP_TIMING_TOPICS)} (in)", f"{TOPIC_CONFIG} (in)",
                            f"{self.get_fully_qualified_name()}/modal_damping",
                            TOPIC_DIAGNOSTICS],
                     f"tip-timing identification on {p.window_revolutions} revolutions, "
                     f"checked every {p.update_period_s:g} s")

    def _on_config(self, msg: String) -> None:
        try:
            rig = json.loads(msg.data).get("tip_timing")
        except (ValueError, AttributeError):
            return
        if isinstance(rig, dict) and isinstance(rig.get("omega_0_rad_s"), (int, float)):
            self.rig = rig

    def _on_tip(self, topic: str, msg: Float64MultiArray) -> None:
        self.received_at = time.monotonic()
        self.revolutions.add(topic, msg)

    def _omega_0(self) -> tuple:
        if self.rig:
            return float(self.rig["omega_0_rad_s"]), "/rotor_config"
        return self.params.k / self.params.seconds_per_tau, "k / seconds_per_tau"

    def _update_tip_timing(self) -> None:
        """Identify on the window when new revolutions have come; publish the status (the last
        verdict again when nothing is new, STALE when the topics fall silent)."""
        from detune_sim.tiptiming.analysis import analyse
        p, window = self.params, self.revolutions
        silent = time.monotonic() - self.received_at
        omega_0, source = self._omega_0()
        extra = (("omega_0_rad_s", f"{omega_0:.6g}"), ("omega_0_from", source))
        name = f"{HARDWARE_ID}: modal damping (tip timing)"
        if silent > SILENT_UPDATES * p.update_period_s:
            self.tip_status = DiagnosticStatus(STALE, name, f"no /tip_timing/* for "
                                               f"{silent:.1f} s", HARDWARE_ID, extra)
        elif len(window.revs) < p.window_revolutions:
            self.tip_status = DiagnosticStatus(
                STALE, name, f"filling the window: {len(window.revs)} of "
                f"{p.window_revolutions} revolutions", HARDWARE_ID, extra)
        elif window.added != self.analysed:
            self.analysed = window.added
            self.tip_stamp = int(round(window.revs[-1][2] * 1e9))
            try:
                result = analyse(window.data(omega_0, self.rig))
            except (BadInput, ComputationFailed, np.linalg.LinAlgError) as exc:
                self.tip_status = DiagnosticStatus(STALE, name, f"no estimate: {exc}",
                                                   HARDWARE_ID, extra)
            else:
                modes = [m for m in result.modes if not m.harmonic]
                labels = [f"sigma={m.ibpa_deg:+.4g}" for m in modes]
                self.pub_damping.publish(encode_float64_multiarray(
                    modal_layout(labels), [m.damping for m in modes]
                    + [m.frequency for m in modes]))
                extra += tuple(("warning", w) for w in result.warnings)
                self.tip_status = tip_timing_status(
                    result, HARDWARE_ID, DampingThresholds(warn_margin=p.warn_margin), extra)
        self.pub_diag.publish(encode_diagnostic_array(self.tip_stamp, FRAME_ID,
                                                      [self.tip_status]))

    def _validate(self, parameters) -> SetParametersResult:
        known = {f.name for f in fields(MonitorParams)}
        try:
            new = replace(self.params, **{p.name: p.value for p in parameters
                                          if p.name in known}).validate()
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if (new.source, new.window_revolutions) != (self.params.source,
                                                    self.params.window_revolutions):
            return SetParametersResult(successful=False, reason="source and window_revolutions "
                                       "are start-up only")
        if new.update_period_s != self.params.update_period_s:
            self.timer.timer_period_ns = int(round(new.update_period_s * 1e9))
        self.params = new
        return SetParametersResult(successful=True)

    def _on_state(self, msg: JointState) -> None:
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.samples and t <= self.samples[-1][0]:
            self.samples.clear()        # time went back: a new run or a replay
        dofs = 2 if msg.name and str(msg.name[0]).endswith("/bending") else 1
        if self.samples and (dofs != self.dofs or len(msg.position) != self.samples[-1][1].size):
            self.samples.clear()        # another rotor: bending-torsion or not, other blades
        self.dofs = dofs                # bending and torsion: (h, alpha) per sample
        self.samples.append((t, np.array(msg.position)))
        self.received_at = time.monotonic()
        horizon = t - int(self.params.window_s * 1e9)
        while self.samples[0][0] < horizon:
            self.samples.popleft()

    def _window(self):
        """Angles since the last gap (lost messages) if they span the window, their sample
        interval (tau) and the last stamp; ValueError saying why not."""
        silent = time.monotonic() - self.received_at
        if silent > SILENT_UPDATES * self.params.update_period_s:
            raise ValueError(f"no {TOPIC_BLADES} for {silent:.1f} s")
        t = np.array([s[0] for s in self.samples], dtype=float) * 1e-9
        step = np.diff(t)
        dt = float(np.median(step)) if step.size else 0.0
        gaps = np.flatnonzero(step > MAX_GAP * dt)
        first = gaps[-1] + 1 if gaps.size else 0
        span = t[-1] - t[first] if t.size else 0.0
        if t.size - first < 3 or span < 0.95 * self.params.window_s:
            raise ValueError(f"filling the window: {span:.4g} of {self.params.window_s:g} s"
                             + (" since a gap" if gaps.size else ""))
        angle = np.stack([s[1] for s in list(self.samples)[first:]])
        return angle, dt / self.params.seconds_per_tau, self.samples[-1][0]

    def _update(self) -> None:
        p = self.params
        if p.source == "tip_timing":
            self._update_tip_timing()
            return
        stamp = self.samples[-1][0] if self.samples else 0
        try:
            angle, dt_tau, stamp = self._window()
            basis = ModalBasis.travelling_waves(angle.shape[1] // self.dofs, p.period,
                                                self.dofs)
            modes = METHODS[p.method](angle, dt_tau, p.k, basis)
        except (ValueError, np.linalg.LinAlgError) as exc:
            status = DiagnosticStatus(STALE, f"{HARDWARE_ID}: modal damping (identified)",
                                      f"no estimate: {exc}", HARDWARE_ID)
        else:
            labels = [m.label for m in modes]
            damping, frequency = [m.damping for m in modes], [m.frequency for m in modes]
            self.pub_damping.publish(encode_float64_multiarray(modal_layout(labels),
                                                               damping + frequency))
            status = assess_damping("identified", labels, damping, frequency,
                                    DampingThresholds(warn_margin=p.warn_margin))
            status = replace(status, hardware_id=HARDWARE_ID,
                             name=status.name.replace(status.hardware_id, HARDWARE_ID))
        self.pub_diag.publish(encode_diagnostic_array(stamp, FRAME_ID, [status]))

def main(args=None) -> int:
    from .common import node_cli
    code = node_cli("detune-monitor-node", "Flutter monitoring from blade angles alone: "
                    "identifies the modal damping of /blade_states on a sliding window.",
                    {f.name: (f.default, DESCRIPTIONS[f.name]) for f in fields(MonitorParams)},
                    args)
    if code is not None:
        return code
    return run(MonitorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
