"""detune_rotor: the paper's rotor simulated live on ROS 2.

Run: ``python -m ros_node [--ros-args -p case:=5 -p real_time_factor:=20.0]`` or
``detune-rotor-node``.  A timer publishes one sample of the simulation per tick (a late tick
catches up, so the rate holds on average); stamps are the simulated time (s since start, as in
the MCAP log), which /clock carries when publish_clock is true.

Topics (layouts as in the MCAP log, detune_sim.telemetry):
  /blade_states       sensor_msgs/msg/JointState, reliable, keep last 10 (the QoS recorded in
                      the MCAP logs; a reliable publisher serves reliable and best-effort
                      subscribers), or best effort keep last 5 with ``qos:=sensor_data``:
                      blade_00.., position rad, velocity rad/s, effort = aerodynamic moment C_M
                      (a bending-torsion rotor file: blade_NN/bending of every blade, h/c,
                      1/s and the lift C_L, then blade_NN/torsion; a pluck moves both motions)
  /modal_damping_eig  std_msgs/msg/Float64MultiArray, reliable, transient local, depth 1: the
                      model's eigenvalues, data = [d per mode..., omega/omega_0 per mode...],
                      mode labels in layout.dim[1].label; on every re-plan and at 1 Hz
  /diagnostics        diagnostic_msgs/msg/DiagnosticArray, reliable, keep last 10, 1 Hz:
                      flutter margin of the model (OK / WARN / ERROR from the least damping),
                      real time (WARN when the requested rate is not kept), model (re-planning,
                      ERROR if a re-plan failed); hardware_id detune_sim/rotor
  /rotor_config       std_msgs/msg/String, reliable, transient local, depth 1: JSON with the
                      parameters and the derived model (time step, fit, structure, eigenvalues)
  /clock              rosgraph_msgs/msg/Clock, best effort, depth 1 (publish_clock:=true)
  /tip_timing/once_per_rev, /tip_timing/toa, /tip_timing/deflection
                      std_msgs/msg/Float64MultiArray, reliable, keep last 10, one message each
                      per revolution stamped at its end, when the rotor file has [tip_timing]
                      or ``tip_timing_probes`` is set (ros_node/tip_timing.py: the run's MCAP
                      layout; a rotor without [scales] then runs at a rig's 5 cm chord and
                      400 m/s, and ``real_time_factor`` defaults to 10 tau per second, 1.25e-3)

Services (each reply ends "at t = T s (simulated)": the /blade_states stamps after T are
the first after the action):
  ~/reset  std_srvs/srv/Trigger  back to rest; with excitation=pluck blade 0 released from
                                 pluck_rad
  ~/kick   std_srvs/srv/Trigger  moment impulse model.KICK_IMPULSE (int C_M dtau) on blade 0
  ~/pause  std_srvs/srv/SetBool  data=true pauses (nothing is published: no stamp after T
                                 until resumed), false resumes

Foxglove (``foxglove_port``, start-up only; 0: off): the same topics, bytes and stamps served
live over the Foxglove WebSocket protocol on ``foxglove_host`` (127.0.0.1 unless given), so
Foxglove connects to ws://HOST:PORT without ROS (telemetry.foxglove_live; latched topics are
sent again to a late subscriber).

Parameters: params.DESCRIPTIONS, and ``qos`` (read only, set at start-up: reliable |
sensor_data, common.BLADE_QOS_HELP), ``foxglove_port``, ``foxglove_host``,
``tip_timing_probes`` (read only).  A bad
value is rejected with its reason and the node runs on; a bad start-up value stops it with exit
status 2.
Changing ``case`` also sets the detunings to that case's values unless they are set with it.
A model change is planned in worker processes while the node keeps publishing the old model; the
blade angles and rates carry over to the new one.
"""
import json
import time
from dataclasses import fields, replace

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

from detune_sim.telemetry.mcap_writer import (CONFIG_TOPIC, FRAME_ID, HARDWARE_ID,
                                              TIP_TIMING_TOPICS, TOPIC_BLADES, TOPIC_CONFIG,
                                              TOPIC_DAMPING_EIG, TOPIC_DIAGNOSTICS, TOPICS,
                                              assess_damping, bending_arrays,
                                              bending_channel_metadata, bending_units,
                                              channel_metadata, joint_names)
from detune_sim.tiptiming.config import rig_scales
from detune_sim.telemetry.ros2_schemas import (ERROR, OK, WARN, DiagnosticStatus,
                                               JointStateEncoder, encode_diagnostic_array,
                                               encode_float64_multiarray, encode_string,
                                               modal_layout)

from .common import BLADE_QOS, BLADE_QOS_HELP, CLOCK_QOS, LATCHED, STREAM, run, startup_line
from .model import SCALES, LiveRotor, Planner, model_spec
from .params import DESCRIPTIONS, RotorParams, base_rotor, case_defaults, rotor_defaults
from .tip_timing import PROBES_HELP, NodeTipTiming, channels, rig_config

NODE_NAME = "detune_rotor"
FOXGLOVE_PORT_HELP = ("serve the topics live to Foxglove on this port (ws://HOST:PORT, no ROS "
                      "needed; 0: off); start-up only")
FOXGLOVE_HOST_HELP = ("address the Foxglove server binds (127.0.0.1: this machine only; "
                      "0.0.0.0: anyone who can reach the port sees the data); start-up only")
DIAGNOSTICS_PERIOD_S = 1.0
KEEP_UP = 0.9            # WARN below this fraction of the requested publish rate
MAX_ANGLE_RAD = 1.0      # a fluttering rotor past this (far outside the linear model) is reset
MAX_BURST = 10           # samples one tick may publish to catch up with the wall clock


class RotorNode(Node):
    def __init__(self, planner: Planner):
        super().__init__(NODE_NAME)
        self.planner = planner
        params = self._declare_parameters()
        self.qos = self.declare_parameter("qos", "reliable", ParameterDescriptor(
            description=BLADE_QOS_HELP, read_only=True)).value
        if self.qos not in BLADE_QOS:
            raise ValueError(f"qos must be one of {' | '.join(BLADE_QOS)}, got {self.qos!r}")
        self.foxglove = self._foxglove_view()
        spec = model_spec(params)
        self.get_logger().info(f"planning {spec.rotor.name} ({params.aero_model} aerodynamics)")
        while (fit := planner.fit(spec, timeout=0.5)) is None:
            if not rclpy.ok():
                raise ExternalShutdownException()
        self.live = LiveRotor(params, fit, scales=self.scales)
        self.target = params            # accepted parameters; the timer re-plans towards them
        self.failed = {}                # RotorParams -> reason its re-plan failed
        self.paused = False
        self.published = 0              # samples published since start (diagnostics: at source)
        self.sim_time_s = 0.0           # monotone across resets and re-plans
        self.encoder = self._encoder()
        self.pub_states = self.create_publisher(JointState, TOPIC_BLADES, BLADE_QOS[self.qos])
        self.pub_eig = self.create_publisher(Float64MultiArray, TOPIC_DAMPING_EIG, LATCHED)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, STREAM)
        self.pub_config = self.create_publisher(String, TOPIC_CONFIG, LATCHED)
        self.pub_clock = self.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.pub_tip = {} if self.tip is None else {
            name: self.create_publisher(Float64MultiArray, name, STREAM)
            for name in TIP_TIMING_TOPICS}
        self._restart_tip_timing()
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_service(Trigger, "~/kick", self._on_kick)
        self.create_service(SetBool, "~/pause", self._on_pause)
        self.add_pre_set_parameters_callback(self._with_case_defaults)
        self.add_on_set_parameters_callback(self._validate)
        self.timer = self.create_timer(1.0 / params.publish_rate_hz, self._tick)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._diagnose)
        self._restart_schedule()
        if self.foxglove is not None:
            self._start_foxglove()
        self._publish_model()
        startup_line(self, [f"{TOPIC_BLADES} ({self.qos})", TOPIC_DAMPING_EIG, TOPIC_DIAGNOSTICS,
                            TOPIC_CONFIG] + (["/clock"] if params.publish_clock else [])
                     + list(self.pub_tip)
                     + ([f"Foxglove {self.foxglove.url}"] if self.foxglove is not None else []),
                     f"publishing {params.publish_rate_hz:g} Hz at real-time factor "
                     f"{params.real_time_factor:g} ({self.live.spec.rotor.name}, fit error "
                     f"{fit.max_error:.2g}, {self.live.sim.model.n_states} states)"
                     + ("" if self.tip is None else f"; tip timing: {self.tip.rig.line()}"))

    # ------------------------------------------------------------------ Foxglove

    def _foxglove_view(self):
        """The live Foxglove view asked for by foxglove_port (checked now: exit 2), or None."""
        port = self.declare_parameter("foxglove_port", 0, ParameterDescriptor(
            description=FOXGLOVE_PORT_HELP, read_only=True)).value
        host = self.declare_parameter("foxglove_host", "127.0.0.1", ParameterDescriptor(
            description=FOXGLOVE_HOST_HELP, read_only=True)).value
        if port == 0:
            return None
        from detune_sim.telemetry.foxglove_live import LiveView, check_address, exposure_line
        check_address(host, port, "foxglove_port")
        line = exposure_line(host, port)
        if line:
            self.get_logger().warn(line)
        return LiveView(host, port, name=NODE_NAME, latched=(TOPIC_CONFIG, TOPIC_DAMPING_EIG))

    def _encoder(self) -> JointStateEncoder:
        """/blade_states' joints: blade_NN, or blade_NN/bending then blade_NN/torsion."""
        return JointStateEncoder(joint_names(self.live.n_blades, self.live.bending), FRAME_ID)

    def _start_foxglove(self) -> None:
        topics = [TOPICS[TOPIC_BLADES], TOPICS[TOPIC_DAMPING_EIG], TOPICS[TOPIC_DIAGNOSTICS],
                  CONFIG_TOPIC]
        bending = (bending_channel_metadata(bending_units(self.scales)) if self.live.bending
                   else None)
        self.foxglove.start([(t.name, t.schema, channel_metadata(
                                 t, self.scales.moment_unit,
                                 bending if t.name == TOPIC_BLADES else None))
                             for t in topics] + (channels() if self.tip is not None else []))

    def _send(self, publisher, topic: str, data: bytes, t_ns: int) -> None:
        """One message to ROS and, when served, to Foxglove: the same bytes and stamp."""
        publisher.publish(data)
        if self.foxglove is not None:
            self.foxglove.log(topic, data, t_ns)

    def destroy_node(self):
        if getattr(self, "foxglove", None) is not None:
            self.foxglove.stop()
        return super().destroy_node()

    # ------------------------------------------------------------------ parameters

    def _declare_parameters(self) -> RotorParams:
        """Declare every field; the model fields default to the rotor's own values (rotor_file,
        else the paper case), so what is not set leaves the rotor as it is."""
        def declare(name, default):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=DESCRIPTIONS[name])).value

        rotor_file = declare("rotor_file", RotorParams.rotor_file)
        case = declare("case", RotorParams.case)
        probes = self.declare_parameter("tip_timing_probes", "", ParameterDescriptor(
            description=PROBES_HELP, read_only=True)).value
        try:
            rotor = base_rotor(rotor_file, case)
            base = replace(RotorParams(), **rotor_defaults(rotor))
        except (ValueError, OSError) as exc:
            raise ValueError(f"rotor_file: {exc}" if rotor_file else str(exc)) from None
        self.tip_config = rig_config(rotor, probes)
        self.scales = SCALES if self.tip_config is None else rig_scales(rotor.scales)
        # the default pace: as many tau per second whatever the scales
        base = replace(base, real_time_factor=base.real_time_factor * self.scales.seconds_per_tau
                       / SCALES.seconds_per_tau)
        values = {f.name: declare(f.name, getattr(base, f.name))
                  for f in fields(RotorParams) if f.name not in ("case", "rotor_file")}
        params = RotorParams(rotor_file=rotor_file, case=case, **values).validate()
        self.tip = None if self.tip_config is None else NodeTipTiming(
            self.tip_config, params.rotor(), params.k, self.scales)
        return params

    def _restart_tip_timing(self) -> None:
        """The tip-timing rotor starts turning now (after a jump of the motion)."""
        if self.tip is not None:
            state, spt = self.live.blade_state(), self.scales.seconds_per_tau
            plunge = () if state.bending is None else (state.bending, state.bending_rate / spt)
            self.tip.restart(self.sim_time_s, state.angle, state.rate / spt, *plunge)

    def _with_case_defaults(self, parameters):
        names = {p.name for p in parameters}
        for p in list(parameters):
            if p.name == "case" and p.type_ == Parameter.Type.INTEGER and p.value in range(1, 6) \
                    and not self.target.rotor_file:
                parameters += [Parameter(n, value=v) for n, v in case_defaults(p.value).items()
                               if n not in names]
        return parameters

    def _validate(self, parameters) -> SetParametersResult:
        known = {f.name for f in fields(RotorParams)}
        try:
            new = self.target.update({p.name: p.value for p in parameters if p.name in known})
        except ValueError as exc:
            self.get_logger().warn(f"rejected parameters: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if self.target.replan(new) == "model":
            self.planner.request(model_spec(new))      # start sampling now
        if self.live.params.replan(new) is None:       # excitation, noise, clock: at once
            self.live.params = new
        self.target = new
        return SetParametersResult(successful=True)

    def _replan(self) -> None:
        """Move the running model towards the accepted parameters once their fit is ready."""
        target, live = self.target, self.live
        if target == live.params or target in self.failed:
            return
        try:
            spec = model_spec(target)
            fit = live.fit if spec == live.spec else self.planner.fit(spec)
            if fit is None:
                return                                   # still sampling: keep the old model
            carry = live.blade_state()
            if live.bending != (spec.rotor.dofs != 1):      # another rotor file's motions
                carry = None
            self.live = LiveRotor(target, fit, carry=carry, scales=self.scales)
            self.encoder = self._encoder()
            if self.tip is not None:
                self.tip = NodeTipTiming(self.tip_config, target.rotor(), target.k, self.scales)
        except (ValueError, ArithmeticError) as exc:
            self.failed[target] = str(exc)
            self.get_logger().error(f"re-plan failed, running on the previous model: {exc}")
            return
        self._restart_tip_timing()
        self.timer.timer_period_ns = int(round(1e9 / target.publish_rate_hz))
        self._restart_schedule()
        self._publish_model()
        self.get_logger().info(f"re-planned: {self.live.spec.rotor.name}, mach {target.mach:g}, "
                               f"k {target.k:g}, dt_tau {self.live.sim.dt_tau:.4g}")

    # ------------------------------------------------------------------ services

    def _on_reset(self, request, response):
        self.live.reset()
        self._restart_tip_timing()
        response.success = True
        response.message = f"reset ({self.live.params.excitation}) {self._at()}"
        return response

    def _on_kick(self, request, response):
        self.live.kick()
        self._restart_tip_timing()
        response.success, response.message = True, f"kicked blade 0 {self._at()}"
        return response

    def _on_pause(self, request, response):
        self.paused = bool(request.data)
        self._restart_schedule()
        state = "paused" if self.paused else "running"
        response.success = True
        response.message = f"{state} {self._at()}"
        return response

    def _at(self) -> str:
        """When a service acted: every /blade_states stamp after this is after the action."""
        return f"at t = {self.sim_time_s:.9g} s (simulated)"

    # ------------------------------------------------------------------ publishing

    def _tick(self) -> None:
        """Publish the samples due by the wall clock: one per tick, a few more after a late
        tick (so the rate holds on average), at most MAX_BURST (then the backlog is dropped)."""
        self._replan()
        if self.paused:
            return
        start = time.perf_counter()
        period = 1.0 / self.live.params.publish_rate_hz
        due = round((start - self._due) / period) + 1       # +- half a period of timer jitter
        for _ in range(min(due, MAX_BURST)):
            self._publish_sample()
        self._due = start + period if due > MAX_BURST else self._due + max(due, 0) * period
        self._window["busy_s"] += time.perf_counter() - start

    def _publish_sample(self) -> None:
        t0 = self.sim_time_s
        steps = self.live.advance(every_step=self.tip is not None)
        self.sim_time_s += self.live.sample_s
        t_ns = self._stamp_ns()
        arrays = (steps.angle[-1:], steps.velocity[-1:], steps.moment[-1:])
        if self.live.bending:              # h/c, 1/s, the lift: the MCAP's bending joints
            arrays = bending_arrays(bending_units(self.scales), *arrays, steps.bending[-1:],
                                    steps.bending_velocity[-1:], steps.lift[-1:])
        self._send(self.pub_states, TOPIC_BLADES, self.encoder.encode([t_ns], *arrays), t_ns)
        if self.tip is not None:
            self._publish_tip_timing(t0, steps)
        if abs(steps.angle[-1]).max() > MAX_ANGLE_RAD:
            self.get_logger().warn(f"blade angle beyond {MAX_ANGLE_RAD} rad (flutter): reset")
            self.live.reset()
            self._restart_tip_timing()
        if self.live.params.publish_clock:
            sec, nanosec = divmod(t_ns, 1_000_000_000)
            self.pub_clock.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
        self._window["samples"] += 1
        self.published += 1

    def _publish_tip_timing(self, t0: float, steps) -> None:
        failed = self.tip.failure
        for topic, t_ns, data in self.tip.feed(t0, steps):
            self._send(self.pub_tip[topic], topic, data, t_ns)
        if self.tip.failure and not failed:          # once, until a revolution succeeds
            self.get_logger().warn(f"tip timing paused until the twist is back in range: "
                                   f"{self.tip.failure}")

    def _stamp_ns(self) -> int:
        return int(round(self.sim_time_s * 1e9))

    def _publish_model(self) -> None:
        self._publish_eig()
        config = {"node": self.get_fully_qualified_name(), "params": self.live.params.as_dict(),
                  "model": self.live.describe(),
                  **({} if self.tip is None else {"tip_timing": self.tip.metadata})}
        self._send(self.pub_config, TOPIC_CONFIG, encode_string(json.dumps(config)),
                   self._stamp_ns())

    def _publish_eig(self) -> None:
        modes = self.live.modes
        labels = [m.label for m in modes]
        data = [m.damping for m in modes] + [m.frequency for m in modes]
        self._send(self.pub_eig, TOPIC_DAMPING_EIG,
                   encode_float64_multiarray(modal_layout(labels), data), self._stamp_ns())

    def _restart_window(self) -> None:
        self._window = {"start": time.perf_counter(), "samples": 0, "busy_s": 0.0}

    def _restart_schedule(self) -> None:
        self._due = time.perf_counter()          # wall time the next sample is due
        self._restart_window()

    def _diagnose(self) -> None:
        modes = self.live.modes
        statuses = [assess_damping("eigen", [m.label for m in modes], [m.damping for m in modes],
                                   [m.frequency for m in modes]),
                    self._real_time_status(), self._model_status()]
        self._send(self.pub_diag, TOPIC_DIAGNOSTICS,
                   encode_diagnostic_array(self._stamp_ns(), FRAME_ID, statuses), self._stamp_ns())
        self._publish_eig()
        self._restart_window()

    def _real_time_status(self) -> DiagnosticStatus:
        p = self.live.params
        elapsed = time.perf_counter() - self._window["start"]
        rate = self._window["samples"] / elapsed
        achieved_rtf = rate * self.live.sample_s
        if self.paused:
            level, message = OK, "paused"
        elif rate >= KEEP_UP * p.publish_rate_hz:
            level, message = OK, f"keeping up: {rate:.1f} Hz"
        else:
            level, message = WARN, (f"cannot keep up: {rate:.1f} of {p.publish_rate_hz:g} Hz "
                                    f"requested (real-time factor {achieved_rtf:.3g} of "
                                    f"{p.real_time_factor:g})")
        values = (("publish_rate_hz", f"{rate:.4g}"),
                  ("requested_rate_hz", f"{p.publish_rate_hz:g}"),
                  ("real_time_factor", f"{achieved_rtf:.4g}"),
                  ("requested_real_time_factor", f"{p.real_time_factor:g}"),
                  ("load", f"{self._window['busy_s'] / elapsed:.3f}"),
                  ("sim_time_s", f"{self.sim_time_s:.9g}"),
                  ("samples_published", str(self.published)))
        return DiagnosticStatus(level, f"{HARDWARE_ID}: real time", message, HARDWARE_ID, values)

    def _model_status(self) -> DiagnosticStatus:
        p = self.live.params
        values = tuple((name, str(value)) for name, value in p.as_dict().items())
        if self.target in self.failed:
            level, message = ERROR, f"re-plan failed: {self.failed[self.target]}"
        elif self.target != p:
            level, message = OK, "re-planning (running on the previous model)"
        else:
            level, message = OK, f"{self.live.spec.rotor.name}, {p.aero_model} aerodynamics"
        return DiagnosticStatus(level, f"{HARDWARE_ID}: model", message, HARDWARE_ID, values)

def main(args=None) -> int:
    from .common import node_cli
    defaults = RotorParams()
    code = node_cli("detune-rotor-node", "The paper's rotor simulated live on ROS 2 (topics "
                    "/blade_states, /modal_damping_eig, /diagnostics, /rotor_config, /clock).",
                    {**{f.name: (getattr(defaults, f.name), DESCRIPTIONS[f.name])
                        for f in fields(RotorParams)},
                     "qos": ("reliable", BLADE_QOS_HELP + "; start-up only"),
                     "foxglove_port": (0, FOXGLOVE_PORT_HELP),
                     "foxglove_host": ("127.0.0.1", FOXGLOVE_HOST_HELP),
                     "tip_timing_probes": ("", PROBES_HELP)}, args)
    if code is not None:
        return code
    planner = Planner()
    try:
        return run(lambda: RotorNode(planner), args)
    finally:
        planner.close()


if __name__ == "__main__":
    raise SystemExit(main())
