"""Where a study's tasks run: an embedded Dask LocalCluster (default), an existing Dask scheduler
(``tcp://HOST:PORT``, or $DASK_SCHEDULER_ADDRESS), or Dask's in-process synchronous scheduler
("synchronous": the reference the distributed runs are compared with bit for bit).

``Runner`` is the small interface the studies use: ``submit`` (lazy task), ``scatter`` (data sent
to every worker once), ``as_completed`` (results in completion order, so that they are persisted
as they arrive) and ``close``.
"""
import contextlib
import os
import sys
import threading
import time
import uuid

import dask
from distributed import Client, LocalCluster
from distributed import as_completed as _dask_as_completed

from ..errors import BadInput, ClusterLost

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
SYNCHRONOUS = "synchronous"
CONNECT_TIMEOUT_S = 5.0    # the whole connect to an existing scheduler, handshake included
MAX_WORKERS = 256
WATCH_S = 1.0              # while waiting for results: is the scheduler there, any worker?
NO_WORKER_NOTE_S = 5.0     # no worker this long: say so (once) and keep waiting



_NOTED = [None]          # a signal the CLI's handler saw (studies/cli._terminate_like_interrupt)


def note_signal(signum) -> None:
    """Record a SIGINT / SIGTERM (None: forget)."""
    _NOTED[0] = signum


def raise_noted_signal() -> None:
    """Raise errors.Interrupted for a recorded signal whose exception was lost (raised inside a
    gc callback, which Python only prints); the record is cleared."""
    signum, _NOTED[0] = _NOTED[0], None
    if signum is not None:
        import signal

        from ..errors import Interrupted
        raise Interrupted(f"interrupted ({signal.Signals(signum).name})", signum)

class _Lazy:
    """A task of the synchronous runner: computed by dask's synchronous scheduler when asked."""

    def __init__(self, fn, args):
        self.fn, self.args = fn, args
        self._result, self._done = None, False

    def compute(self):
        if not self._done:
            self._result, self._done = self._compute(), True
        return self._result

    def _compute(self):
        args = [a.compute() if isinstance(a, _Lazy) else
                [x.compute() if isinstance(x, _Lazy) else x for x in a] if isinstance(a, list) else a
                for a in self.args]
        return dask.delayed(self.fn, pure=False)(*args).compute(scheduler="synchronous")


class Runner:
    """Tasks on a dask.distributed Client, or in-process (``client=None``: synchronous)."""

    def __init__(self, client=None, cluster=None, description=SYNCHRONOUS, progress=False,
                 address=None):
        self.client, self.cluster, self.description = client, cluster, description
        self.address = address             # 'at tcp://...' of an existing scheduler
        self.progress = progress and client is not None
        self._token = uuid.uuid4().hex[:8]
        self.lost = False                  # the scheduler went away (ClusterLost raised)
        self._no_workers_since, self._noted = None, False

    @property
    def dashboard(self) -> str | None:
        """The dashboard's link, if the scheduler serves one: it needs bokeh where the
        scheduler runs (without it the http server serves no dashboard pages)."""
        if self.client is None:
            return None
        try:
            if "dashboard" not in self.client.scheduler_info(n_workers=0).get("services", {}):
                return None
            link = self.client.dashboard_link
            if self.cluster is not None:
                return link if _has_bokeh() else None
            # a scheduler elsewhere: its own bokeh decides; without it, distributed serves
            # MissingBokeh ('Dask needs bokeh... for the dashboard') at /status
            import urllib.request
            with urllib.request.urlopen(link, timeout=2.0) as page:
                body = page.read(4096)
            return None if b"for the dashboard" in body else link
        except Exception:                  # noqa: BLE001 (cosmetic: never fail a study on it)
            return None

    @property
    def n_workers(self) -> int:
        if self.client is None:
            return 1
        with self._guard():
            return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def submit(self, fn, *args, name="task"):
        if self.client is None:
            return _Lazy(fn, args)
        with self._guard():
            return self.client.submit(fn, *args, key=f"{name}-{self._token}-{uuid.uuid4().hex[:8]}",
                                      pure=False)

    def scatter(self, data):
        """Data every task of the study needs: on every worker once (broadcast), never per task."""
        if self.client is None:
            return data
        with self._guard():
            return self.client.scatter(data, broadcast=True, hash=False)

    def as_completed(self, futures):
        for pair in self._as_completed(futures):
            yield pair
            raise_noted_signal()

    def _as_completed(self, futures):
        """(future, result) pairs as they complete; a failed task raises its exception.

        ClusterLost (one line) when the scheduler goes away (distributed cancels every future
        with reason 'scheduler-connection-lost'; its as_completed(with_results=True) would hand
        the FutureCancelledError back as a result) or a task's workers keep dying
        (KilledWorker).  A worker lost on the way is not a fault: the scheduler runs its tasks
        again on the others (the results are the same: they depend on the task's arguments
        only); every worker lost takes the scattered data with it: ClusterLost too.  While no
        worker is connected (none started yet) it says so once on stderr and waits.  Each
        future is released once its result has been handed out."""
        futures = list(futures)
        if self.client is None:
            for f in futures:
                yield f, f.compute()
            return
        if self.progress and futures:
            _progress_bar(futures, self.client)
        with self._guard():
            ac = _dask_as_completed(futures, loop=self.client.loop, with_results=True)
        next_check = time.monotonic() + WATCH_S
        while True:
            raise_noted_signal()
            with self._guard():
                if ac.is_empty():
                    return
                batch = ac.next_batch(block=False)
                if not batch:
                    with ac.thread_condition:
                        ac.thread_condition.wait(timeout=0.1)
                    if time.monotonic() >= next_check:
                        self._watch()
                        next_check = time.monotonic() + WATCH_S
                    continue
            for f, result in batch:
                if f.status == "cancelled" or isinstance(result, BaseException):
                    self._lost_by(result)
                yield f, result
                # handed out (and persisted by the caller): let the workers forget it, so that
                # a worker lost later does not make the scheduler compute it again
                with contextlib.suppress(Exception):
                    f.release()

    def results(self, futures):
        """Results in the order of `futures` (waits for all; ClusterLost as as_completed)."""
        if self.client is None:
            return [f.compute() for f in futures]
        futures = list(futures)
        got = {}
        for f, r in self.as_completed(futures):
            got[f.key] = r
        return [got[f.key] for f in futures]

    def close(self):
        if self.client is not None:
            if self.lost:
                _discard(self.client)          # quickly: there is no scheduler to say goodbye to
            else:
                self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception) if self.lost else contextlib.nullcontext():
                self.cluster.close()

    # ---------------------------------------------------------------- a lost cluster
    def _lost_by(self, exc):
        """Raise ClusterLost for a cancelled future's error / a KilledWorker / a closed client."""
        self.lost = True
        reason = getattr(exc, "reason", None)
        status = getattr(self.client, "status", "?")
        if type(exc).__name__ == "KilledWorker":
            raise ClusterLost(f"Dask workers kept dying while running a task ({exc}): see "
                              f"the workers' logs (out of memory?)") from None
        if reason == "scheduler-connection-lost" or status not in ("running",):
            where = self.address or "of the local cluster"
            raise ClusterLost(f"lost the connection to the Dask scheduler {where}") from None
        where = self.address or "of the local cluster"
        if not self._worker_count(default=1):                            # the data scattered to them went too
            raise ClusterLost(f"every Dask worker of the scheduler {where} went away, and "
                              f"the data the study had sent them with them") from None
        raise ClusterLost(f"a task was cancelled on the Dask scheduler {where} (reason: "
                          f"{reason or type(exc).__name__})") from None

    @contextlib.contextmanager
    def _guard(self):
        """Errors of a client whose scheduler is gone -> ClusterLost."""
        try:
            yield
        except ClusterLost:
            raise
        except (KeyboardInterrupt, SystemExit, GeneratorExit):
            raise
        except BaseException as exc:               # noqa: BLE001 (sorted out below)
            import asyncio
            if isinstance(exc, asyncio.CancelledError) or type(exc).__name__ == "KilledWorker" \
                    or getattr(self.client, "status", "running") != "running":
                self._lost_by(exc)
            raise

    def _watch(self):
        """Every WATCH_S while waiting: the client still connected, some worker there."""
        if self.client.status != "running":
            self._lost_by(None)
        n = self._worker_count(default=None)
        if n is None:                              # no answer now: the next look will tell
            return
        now = time.monotonic()
        if n:
            self._no_workers_since = None
            return
        if self._no_workers_since is None:
            self._no_workers_since = now
        elif now - self._no_workers_since >= NO_WORKER_NOTE_S and not self._noted:
            self._noted = True
            print(f"# no Dask worker is connected to the scheduler "
                  f"{self.address or 'of the local cluster'}: waiting for one "
                  "(Ctrl-C stops: the results written are kept, --resume continues)",
                  file=sys.stderr, flush=True)

    def _worker_count(self, default):
        """The scheduler's worker count, asked with a 2 s bound (a stalled scheduler's reply
        has no timeout); `default` without an answer."""
        info = _bounded(lambda: self.client.scheduler_info(n_workers=0),
                        time.monotonic() + 2.0)
        try:
            return int(info["n_workers"])
        except (TypeError, KeyError, ValueError):  # _TIMEOUT, an exception, another reply
            return default

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def task_id(future):
    """A key identifying a submitted task (dask key, or the lazy task's id)."""
    return getattr(future, "key", None) or id(future)


def _progress_bar(futures, client):
    """Dask's text progress bar, in a thread of its own (the caller keeps persisting results)."""
    from distributed.diagnostics.progressbar import TextProgressBar

    def show():
        try:
            TextProgressBar(futures, scheduler=client.scheduler.address)
        except Exception:          # the bar is cosmetic: never let it break a study
            pass
    threading.Thread(target=show, daemon=True).start()


def resolve_address(scheduler):
    """The scheduler to use: the argument, else $DASK_SCHEDULER_ADDRESS, else None (local)."""
    if scheduler is None:
        scheduler = os.environ.get(SCHEDULER_ENV) or None
    return scheduler


def check_workers(workers):
    if workers is None:
        return None
    if isinstance(workers, bool) or int(workers) != workers or not 1 <= workers <= MAX_WORKERS:
        raise BadInput(f"--workers must be an integer in [1, {MAX_WORKERS}], got {workers}")
    return int(workers)


def connect(scheduler=None, workers=None, progress=None, quiet=False) -> Runner:
    """A Runner: 'synchronous', an existing scheduler's address, or (None) a new LocalCluster of
    `workers` single-threaded worker processes on 127.0.0.1 (default: one per core).

    BadInput (one line, exit 2) for a malformed address, or one where no Dask scheduler answers
    within CONNECT_TIMEOUT_S (the whole connect, handshake included: ``identify``), saying what
    was found there.
    """
    workers = check_workers(workers)
    scheduler = resolve_address(scheduler)
    progress = sys.stdout.isatty() if progress is None else progress
    if scheduler == SYNCHRONOUS:
        return Runner(description="dask synchronous scheduler (in-process)")
    if scheduler is not None:
        if workers is not None:
            raise BadInput("--workers applies to the local cluster only, not with --scheduler")
        text = str(scheduler)
        if "://" not in text or not text.split("://", 1)[1]:
            raise BadInput(f"--scheduler must be an address like tcp://HOST:8786, got '{text}'")
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        identify(text, deadline)
        client = _client(text, deadline)
        runner = Runner(client, None, f"Dask scheduler {text}", progress, address=f"at {text}")
    else:
        n = workers or os.cpu_count() or 1
        # the scheduler's http server (the dashboard with bokeh, else health and metrics
        # only) on a free port: it otherwise tries 8787, warning when another cluster has it
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               scheduler_port=0, dashboard_address="127.0.0.1:0")
        client = Client(cluster, set_as_default=False)
        runner = Runner(client, cluster, f"Dask LocalCluster, {n} worker(s) at "
                                         f"{cluster.scheduler_address}", progress)
    if not quiet:
        dash = runner.dashboard
        print(f"# {runner.description}" + (f"; dashboard: {dash}" if dash else ""),
              file=sys.stderr)
    return runner


def _has_bokeh() -> bool:
    import importlib.util
    return importlib.util.find_spec("bokeh") is not None


# ------------------------------------------------------------------ what answers at an address
#
# distributed's own connect (distributed.comm.core.connect) bounds the TCP connect by its
# timeout, but then reads the peer's handshake with no timeout at all ("deliberately not subject
# to timeouts", distributed/comm/tcp.py), and it takes the first 8 bytes it reads for a frame
# length: an HTTP server (a dashboard port, a proxy) either waits for a request forever (the
# hang) or answers 'HTTP/1.1' -- 3.5e18 bytes ('Unable to allocate 3.07 EiB').  So before the
# Client, ``identify`` looks at the address itself: a Dask server sends its handshake at once
# (Server.on_connection writes first), a small frame of msgpack; then it asks who is there with
# distributed's comm, all under one deadline.

GREETING_S = 1.0            # a Dask server greets at once (ms); silence this long: ask in HTTP


def identify(address: str, deadline: float) -> dict:
    """The identity of the Dask scheduler at address (its 'identity' reply), or BadInput saying
    in one line what is there instead: nothing, no answer, an HTTP server (the Dask dashboard:
    then which scheduler it belongs to), a Dask worker, something else.  Bounded by deadline
    (time.monotonic()) in everything, name resolution included."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, loc = parse_address(address, strict=True)
        host, port = parse_host_port(loc) if scheme in ("tcp", "tls") else (None, None)
    except (ValueError, TypeError) as exc:
        raise BadInput(f"--scheduler: '{address}' is not a Dask address like tcp://HOST:8786 "
                       f"({exc})") from None
    where = f"at {address}"
    if host is not None:
        found = _bounded(lambda: _greeting(host, port, scheme, deadline), deadline)
        if found is _TIMEOUT:
            raise BadInput(f"--scheduler: cannot reach the Dask scheduler {where} (no answer "
                           f"within {CONNECT_TIMEOUT_S:g} s)")
        if isinstance(found, str):
            raise BadInput(f"--scheduler: {found}")
    info = _bounded(lambda: _ask_identity(address, deadline), deadline)
    if info is _TIMEOUT:
        raise BadInput(f"--scheduler: cannot reach the Dask scheduler {where} (no answer to "
                       f"the Dask handshake within {CONNECT_TIMEOUT_S:g} s)")
    if isinstance(info, BaseException):
        reason = " ".join(str(info).split()) or type(info).__name__
        raise BadInput(f"--scheduler: cannot reach the Dask scheduler {where} ({reason})")
    kind = info.get("type") if isinstance(info, dict) else None
    if kind == "Scheduler":
        return info
    if kind == "Worker" and info.get("scheduler"):
        raise BadInput(f"--scheduler: {address} is a Dask worker, not a scheduler; its scheduler "
                       f"is {info['scheduler']}")
    what = f"a Dask {kind}" if isinstance(kind, str) else "a Dask server"
    raise BadInput(f"--scheduler: {address} is {what}, not a scheduler")


_TIMEOUT = object()


def _bounded(fn, deadline):
    """fn() in a daemon thread, waited for until deadline: its result, the exception it
    raised, or _TIMEOUT (the thread is left to end by itself)."""
    box = []

    def run():
        try:
            box.append(fn())
        except BaseException as exc:      # noqa: BLE001 (handed to the caller)
            box.append(exc)
    t = threading.Thread(target=run, daemon=True, name="detune-sim-connect")
    t.start()
    t.join(max(0.0, deadline - time.monotonic()))
    return box[0] if box else _TIMEOUT


def _left(deadline):
    left = deadline - time.monotonic()
    if left <= 0:
        raise TimeoutError
    return left


def _greeting(host, port, scheme, deadline):
    """None if a Dask server greets at host:port (tcp: its handshake frame; tls: the TCP
    connect only), else one line saying what is there; _TIMEOUT when out of time."""
    import socket

    addr = f"{scheme}://{host}:{port}"
    try:
        sock = socket.create_connection((host, port), timeout=_left(deadline))
    except TimeoutError:
        return _TIMEOUT
    except socket.gaierror as exc:
        return f"cannot reach the Dask scheduler at {addr} (unknown host {host}: {exc.strerror})"
    except OSError as exc:
        reason = "connection refused: nothing listens there" if isinstance(
            exc, ConnectionRefusedError) else (exc.strerror or str(exc) or type(exc).__name__)
        return f"cannot reach the Dask scheduler at {addr} ({reason})"
    with sock:
        if scheme != "tcp":
            return None
        try:
            head = _recv(sock, 8, min(GREETING_S, _left(deadline)))
        except TimeoutError:
            return _TIMEOUT
        if _is_dask_greeting(head, sock, deadline):
            return None
        if head:
            return f"{addr} is {_describe(head + _recv_some(sock, deadline))}, not a Dask scheduler"
        if _closed(sock):
            return f"{addr} closed the connection at once: not a Dask scheduler"
        # silent: a Dask server would have greeted; ask in HTTP (dashboards, proxies, web servers)
        try:
            sock.sendall(f"GET /json/identity.json HTTP/1.0\r\nHost: {host}:{port}\r\n\r\n"
                         .encode())
            reply = _recv_some(sock, deadline, until_close=True)
        except OSError:
            reply = b""
        if _is_dask_greeting(reply[:8], None, deadline, rest=reply[8:]):
            return None                    # a Dask server slower to greet than GREETING_S
        if reply:
            return f"{addr} is {_describe(reply)}, not a Dask scheduler" + _dashboard_hint(reply)
        return (f"{addr} accepts connections but says nothing (no Dask handshake within "
                f"{GREETING_S:g} s): not a Dask scheduler")


def _recv(sock, n, timeout) -> bytes:
    """Up to n bytes: fewer at end of stream or after `timeout` s of silence once something
    came; TimeoutError only when nothing at all came and time is out."""
    import socket

    sock.settimeout(timeout)
    data = b""
    while len(data) < n:
        try:
            chunk = sock.recv(n - len(data))
        except socket.timeout:
            break
        except OSError:
            break
        if not chunk:
            break
        data += chunk
    return data


def _recv_some(sock, deadline, until_close=False, limit=1 << 16) -> bytes:
    try:
        timeout = min(GREETING_S, _left(deadline))
    except TimeoutError:
        return b""
    data = _recv(sock, limit, timeout) if until_close else _recv(sock, 4096, min(0.2, timeout))
    return data


def _closed(sock) -> bool:
    import socket
    sock.settimeout(0.0)
    try:
        return sock.recv(1, socket.MSG_PEEK) == b""
    except (BlockingIOError, socket.timeout):
        return False
    except OSError:
        return True


def _is_dask_greeting(head: bytes, sock, deadline, rest=None) -> bool:
    """head: the first 8 bytes; a Dask frame: their length (small), then the handshake (read
    from sock, or given as rest)."""
    if len(head) != 8:
        return False
    size = int.from_bytes(head, "little")
    if not 16 <= size <= 1 << 16:
        return False
    if rest is None:
        try:
            rest = _recv(sock, size, min(GREETING_S, _left(deadline)))
        except TimeoutError:
            return False
    return len(rest) >= size and _is_dask_handshake(rest[:size])


def _is_dask_handshake(body: bytes) -> bool:
    """body: pack_frames of the handshake (n_frames, their lengths, msgpack frames)."""
    try:
        import msgpack
        n = int.from_bytes(body[:8], "little")
        if not 1 <= n <= 16:
            return False
        lengths = [int.from_bytes(body[8 + 8 * i:16 + 8 * i], "little") for i in range(n)]
        start = 8 + 8 * n
        msg = msgpack.unpackb(body[start:start + lengths[0]], raw=False)
        return isinstance(msg, dict) and "python" in msg and "pickle-protocol" in msg
    except Exception:                      # noqa: BLE001 (anything else is not a handshake)
        return False


def _describe(data: bytes) -> str:
    """What kind of server sent `data`, in a few words."""
    text = data.decode("latin-1")
    first = text.split("\r\n", 1)[0].split("\n", 1)[0].strip()
    if text.startswith("HTTP/"):
        server = ""
        for line in text.split("\r\n")[1:]:
            if not line:
                break
            name, _, value = line.partition(":")
            if name.strip().lower() == "server" and value.strip():
                server = f" ({value.strip()[:60]})"
        return f"an HTTP server{server}"
    if text.startswith("SSH-"):
        return f"an SSH server ({first[:60]})"
    if first and all(32 <= ord(c) < 127 for c in first):
        return f"a server that says '{first[:60]}'"
    return "a server speaking another protocol"


def _dashboard_hint(reply: bytes) -> str:
    """The Dask dashboard's /json/identity.json names its scheduler: say which."""
    import json

    body = reply.split(b"\r\n\r\n", 1)[-1]
    try:
        info = json.loads(body.decode())
    except (ValueError, UnicodeDecodeError):
        return ""
    if isinstance(info, dict) and info.get("type") == "Scheduler" and info.get("address"):
        return (f": it is the dashboard of the Dask scheduler at {info['address']}; use "
                f"--scheduler {info['address']}")
    return ""


def _ask_identity(address, deadline):
    """The peer's reply to Dask's 'identity' (distributed's comm, its handshake included),
    all within deadline: asyncio.wait_for around the whole exchange."""
    import asyncio

    from distributed.comm import connect as dask_connect

    async def ask():
        comm = await dask_connect(address, timeout=_left(deadline))
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    async def bounded():
        return await asyncio.wait_for(ask(), _left(deadline))

    return asyncio.run(bounded())


def _client(address, deadline) -> "Client":
    """Client(address), bounded by the deadline too (at least 1 s more): its constructor
    repeats distributed's unbounded handshake read, so it runs in a daemon thread and is left
    behind, marked closed, if the deadline passes.  A Client whose constructor failed is closed
    at once and marked closed (its __del__ would wait 10 s and print a traceback)."""
    client = Client.__new__(Client)
    end = max(deadline, time.monotonic() + 1.0)
    done = _bounded(lambda: client.__init__(address, timeout=max(1.0, end - time.monotonic()),
                                            set_as_default=False), end)
    if done is _TIMEOUT or isinstance(done, BaseException):
        _discard(client, wait=done is not _TIMEOUT)
        reason = (f"no answer to the Dask handshake within {CONNECT_TIMEOUT_S:g} s"
                  if done is _TIMEOUT else
                  str(done).strip().splitlines()[0] if str(done).strip() else type(done).__name__)
        raise BadInput(f"--scheduler: cannot reach the Dask scheduler at {address} "
                       f"({reason})") from None
    return client


def _discard(client, wait=True):
    """Close a half-built or lost Client quickly (wait: up to 1 s) and make its __del__ a
    no-op."""
    if wait:
        with contextlib.suppress(Exception):
            if getattr(client, "status", "closed") not in ("closed", "newly-created"):
                client.close(timeout=1)
    with contextlib.suppress(Exception):
        client.status = "closed"


def start_study(out, config, resume, scheduler, workers, progress, runner=None):
    """Check the study folder and the worker count before any expensive work, connect (unless a
    runner is given) and open the folder.  Returns (runner, own: whether to close it, out)."""
    from .store import open_study

    open_study(out, config, resume, create=False)
    check_workers(workers)
    own = runner is None
    runner = connect(scheduler, workers, progress) if own else runner
    try:
        return runner, own, open_study(out, config, resume)
    except BaseException:
        if own:
            runner.close()
        raise
