"""A Foxglove WebSocket client for the tests (the `websockets` package, no foxglove code):
connect with the protocol's subprotocol, read serverInfo and advertise, subscribe, and collect
binary message data (opcode 1: subscription id u32, log time u64, payload)."""
import asyncio
import json
import socket
import struct
import time

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


def free_port() -> int:
    """A port free on 127.0.0.1 right now (the kernel's pick)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _connect(url, timeout):
    import websockets
    deadline = time.monotonic() + timeout
    while True:
        try:
            return await websockets.connect(url, subprotocols=SUBPROTOCOLS, max_queue=None,
                                            max_size=None, open_timeout=5)
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)


async def _collect(url, topics, done, connect_timeout, timeout):
    ws = await _connect(url, connect_timeout)
    info, channels, messages = None, {}, {}
    try:
        deadline = time.monotonic() + timeout
        while not all(t in {c["topic"] for c in channels.values()} for t in topics):
            frame = json.loads(await asyncio.wait_for(ws.recv(), deadline - time.monotonic()))
            if frame["op"] == "serverInfo":
                info = frame
            elif frame["op"] == "advertise":
                channels.update({c["id"]: c for c in frame["channels"]})
        wanted = {cid: c for cid, c in channels.items() if c["topic"] in topics}
        subscriptions = {i: c["topic"] for i, (cid, c) in enumerate(wanted.items(), start=1)}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": cid} for i, cid in enumerate(wanted, start=1)]}))
        messages = {t: [] for t in topics}
        while not done(messages):
            frame = await asyncio.wait_for(ws.recv(), deadline - time.monotonic())
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                messages[subscriptions[sub]].append((log_time, frame[13:]))
    finally:
        await ws.close()
    return info, channels, messages


def collect(url, topics, done, connect_timeout=120.0, timeout=300.0):
    """(serverInfo, advertised channels by id, {topic: [(log_time_ns, payload)]}) once
    done(messages) is true; subscribes to `topics` in one request."""
    return asyncio.run(_collect(url, list(topics), done, connect_timeout, timeout))


def watch_run(proc, port, topics, done, timeout=120.0):
    """collect() from a `detune-sim run --foxglove PORT` child until done, then its end:
    (server info, channels, messages, stdout, stderr); the child killed if it outlives this."""
    try:
        info, channels, live = collect(f"ws://127.0.0.1:{port}", topics, done)
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return info, channels, live, out, err
