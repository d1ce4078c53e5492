"""Live Foxglove view: a Foxglove WebSocket server (the official ``foxglove-sdk``, optional
extra ``[foxglove]``, imported only here and only when a server starts) carrying the telemetry
channels with the MCAP's topics, ros2msg schemas, cdr encoding, channel metadata, bytes and
log times (simulated time), so Foxglove connects to ``ws://HOST:PORT`` with no ROS install.

Who gets in: the server binds 127.0.0.1 unless a host is given; a non-local bind is announced
with one line (anyone who can reach the port sees the data; the protocol has no login).

What a client gets: every message logged after it subscribed.  The Foxglove protocol has no
latching, so the latched topics (/rotor_config, /modal_damping_eig) are sent again to a client
that subscribes after them.  The server queues up to ``backlog`` messages per client and drops
the oldest when a client falls behind (the SDK's rule; the SDK logs it, and ``lost_warnings``
counts those log lines); ``rate_hz`` paces the logging (a token bucket) so that a client reading
at that rate loses nothing.
"""
import logging
import math
import os
import socket
import sys
import threading
import time

DEFAULT_PORT = 8765
BACKLOG = 1 << 16          # messages queued per client (~30 MB of blade states at most)
BURST_S = 0.05             # pacing: at most rate_hz * BURST_S messages ahead of the rate
SETTLE_S = 0.2             # a client's subscriptions are complete after this long without one
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
INSTALL_HINT = "needs foxglove-sdk: pip install -e '.[foxglove]' (make installs it)"


def parse_address(text: str, option: str = "--foxglove") -> tuple:
    """'[HOST:]PORT' -> (host, port); host 127.0.0.1 when not given; '[::1]:PORT' for IPv6."""
    text = str(text).strip()
    host, sep, port = text.rpartition(":")
    if not sep:
        host = "127.0.0.1"
    host = host.strip("[]") if host.startswith("[") else host
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"{option}: expected [HOST:]PORT (e.g. 8765 or 0.0.0.0:8765), got "
                         f"'{text}'") from None
    if not host:
        raise ValueError(f"{option}: empty host in '{text}'; expected [HOST:]PORT")
    return host, number


def check_address(host: str, port: int, option: str = "--foxglove") -> None:
    """A port the server can listen on, before any work: 0-65535 (0: any free port), not
    privileged (< 1024) unless root, the host known and the port not in use (a real bind of
    the same address, SO_REUSEADDR as the server's listener).  One-line ValueError otherwise."""
    if not 0 <= port <= 65535:
        raise ValueError(f"{option}: port must be 0-65535 (0: any free port), got {port}")
    if 0 < port < 1024 and os.geteuid() != 0:
        raise ValueError(f"{option}: port {port} is privileged (below 1024) and this process is "
                         f"not root; use a port from 1024 to 65535, e.g. {DEFAULT_PORT}")
    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as exc:
        raise ValueError(f"{option}: unknown host '{host}' ({exc.strerror})") from None
    probe = socket.socket(family, kind, proto)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind(address)
        probe.listen(1)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if exc.errno in (98, 48):        # EADDRINUSE (Linux, macOS)
            raise ValueError(f"{option}: {host}:{port} is in use ({reason}); choose another "
                             "port, or 0 for any free one") from None
        raise ValueError(f"{option}: cannot listen on {host}:{port} ({reason})") from None
    finally:
        probe.close()


def is_local(host: str) -> bool:
    return host in LOCAL_HOSTS or host.startswith("127.")


def exposure_line(host: str, port: int) -> str | None:
    """The one line a non-local bind prints (None for a loopback address)."""
    if is_local(host):
        return None
    return (f"foxglove: listening on {host}:{port}, not only this machine: anyone who can reach "
            "that port sees the run's data (the protocol has no login)")


class _LogCounter(logging.Handler):
    """The SDK's own log lines (Rust, forwarded to Python logging): 'outbox ... full' means a
    client fell behind and lost its oldest messages; warnings and errors go to stderr."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.lost = 0

    def emit(self, record):
        message = record.getMessage()
        if "outbox for client" in message and "full" in message:
            self.lost += 1
        elif record.levelno >= logging.WARNING:
            sys.stderr.write(f"foxglove: {' '.join(message.split())}\n")


class LiveView:
    """One Foxglove WebSocket server and its channels.

    ``start(channels)`` (channels: [(topic, schema, metadata)], schema a ros2_schemas.Ros2Schema)
    binds and advertises; ``log(topic, data, t_ns)`` / ``log_many`` send (paced to rate_hz
    messages per second when given); ``wait_for_client`` / ``wait_until_alone`` block while
    ``stopped()`` is false; ``stop()`` closes.  ``counts`` holds the messages logged per topic,
    ``resent`` the latched ones sent again to a late subscriber."""

    def __init__(self, host="127.0.0.1", port=DEFAULT_PORT, *, name="detune_sim", rate_hz=None,
                 backlog=BACKLOG, latched=(), say=None):
        self.host, self.requested_port, self.name = host, port, name
        self.rate_hz, self.backlog, self.latched = rate_hz, backlog, set(latched)
        self.say = say or (lambda line: None)
        self.server = None
        self.channels, self.counts, self.resent = {}, {}, {}
        self._last = {}                     # latched topic -> (data, t_ns)
        self._subscribed = {}               # (client, channel id) -> topic
        self._lock = threading.RLock()
        self._last_change = 0.0
        self._changed = threading.Condition(self._lock)
        self._logs = _LogCounter()
        self._tokens, self._refilled = 0.0, None

    # ------------------------------------------------------------ server
    @property
    def port(self) -> int:
        return self.server.port if self.server is not None else self.requested_port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    @property
    def lost_warnings(self) -> int:
        return self._logs.lost

    def start(self, channels) -> "LiveView":
        try:
            import foxglove
            from foxglove import Channel, Context, Schema
        except ImportError as exc:
            raise ValueError(f"the live Foxglove view {INSTALL_HINT} ({exc})") from None
        logger = logging.getLogger("foxglove")
        if self._logs not in logger.handlers:
            logger.addHandler(self._logs)
        logger.setLevel(logging.INFO)
        logger.propagate = False
        self.context = Context()
        try:
            self.server = foxglove.start_server(
                name=self.name, host=self.host, port=self.requested_port, context=self.context,
                server_listener=self, message_backlog_size=self.backlog)
        except Exception as exc:   # noqa: BLE001 - the SDK raises its own error type
            raise ValueError(f"cannot serve Foxglove on {self.host}:{self.requested_port} "
                             f"({' '.join(str(exc).split())})") from None
        for topic, schema, metadata in channels:
            self.channels[topic] = Channel(
                topic, schema=Schema(name=schema.name, encoding="ros2msg",
                                     data=schema.definition.encode()),
                message_encoding="cdr", context=self.context,
                metadata={str(k): str(v) for k, v in metadata.items()})
            self.counts[topic] = 0
        return self

    def stop(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None

    # ------------------------------------------------------------ ServerListener
    def on_subscribe(self, client, channel) -> None:
        with self._changed:
            self._subscribed[(client.id, channel.id)] = channel.topic
            self._last_change = time.monotonic()
            self._changed.notify_all()
            last = self._last.get(channel.topic)
            if last is not None:             # a latched topic's last message, for this client
                self.channels[channel.topic].log(last[0], log_time=last[1])
                self.resent[channel.topic] = self.resent.get(channel.topic, 0) + 1

    def on_unsubscribe(self, client, channel) -> None:
        with self._changed:
            self._subscribed.pop((client.id, channel.id), None)
            self._last_change = time.monotonic()
            self._changed.notify_all()

    def subscribers(self, topic: str | None = None) -> int:
        """Clients subscribed to topic (any topic: None)."""
        with self._lock:
            return len({c for (c, _), t in self._subscribed.items() if topic in (None, t)})

    def wait_for_client(self, topic: str, timeout: float, stopped=lambda: False) -> bool:
        """Until a client has subscribed to topic (and SETTLE_S passed without another
        subscription: the rest of its request), timeout s pass (inf: no limit) or stopped()."""
        return self._wait(lambda: self.subscribers(topic) > 0
                          and time.monotonic() - self._last_change > SETTLE_S, timeout, stopped)

    def wait_until_alone(self, timeout: float, stopped=lambda: False) -> bool:
        """Until every client has left (unsubscribed or disconnected), timeout s or stopped()."""
        return self._wait(lambda: self.subscribers() == 0, timeout, stopped)

    def _wait(self, done, timeout, stopped) -> bool:
        deadline = time.monotonic() + timeout if math.isfinite(timeout) else math.inf
        while not done():
            if stopped() or time.monotonic() >= deadline:
                return done()
            with self._changed:
                self._changed.wait(0.05)
        return True

    # ------------------------------------------------------------ messages
    def log(self, topic: str, data: bytes, t_ns: int) -> None:
        """One message, logged at t_ns (also its receive time in Foxglove)."""
        self._pace(1)
        if topic in self.latched:            # kept for a late subscriber (on_subscribe)
            with self._lock:
                self._last[topic] = (data, int(t_ns))
                self.channels[topic].log(data, log_time=int(t_ns))
        else:
            self.channels[topic].log(data, log_time=int(t_ns))
        self.counts[topic] += 1

    def log_many(self, topic: str, block: bytes, size: int, t_ns, stopped=lambda: False):
        """len(t_ns) messages of `size` bytes each, back to back in `block` (as
        ros2_schemas.JointStateEncoder.encode gives them); pacing stops once stopped()."""
        channel, view = self.channels[topic], memoryview(block)
        step = max(1, int(self.rate_hz * BURST_S)) if self.rate_hz else len(t_ns)
        for first in range(0, len(t_ns), step):
            last = min(first + step, len(t_ns))
            if not stopped():
                self._pace(last - first)
            for i in range(first, last):
                channel.log(bytes(view[i * size:(i + 1) * size]), log_time=int(t_ns[i]))
            self.counts[topic] += last - first

    def _pace(self, n: int) -> None:
        """Token bucket: rate_hz tokens per second, at most rate_hz * BURST_S in store."""
        if not self.rate_hz:
            return
        now = time.perf_counter()
        cap = max(1.0, self.rate_hz * BURST_S)
        if self._refilled is None:
            self._tokens, self._refilled = cap, now
        self._tokens = min(cap, self._tokens + (now - self._refilled) * self.rate_hz)
        self._refilled = now
        if self._tokens < n:
            time.sleep((n - self._tokens) / self.rate_hz)
            self._refilled = time.perf_counter()
            self._tokens = 0.0
        else:
            self._tokens -= n

    def report(self) -> dict:
        """What was sent: url, messages per topic and in all, latched re-sends, loss warnings."""
        return {"url": self.url, "messages": dict(self.counts), "total": sum(self.counts.values()),
                "resent_latched": dict(self.resent), "rate_hz": self.rate_hz,
                "backlog": self.backlog, "lost_warnings": self.lost_warnings}
