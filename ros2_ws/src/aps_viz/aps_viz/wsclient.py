"""A minimal Foxglove WebSocket protocol client (tests, bench): written from the protocol, not
the SDK: subprotocol negotiation, serverInfo/advertise, subscribe, message data, time,
playback control and playback state. Built on ``websockets`` (asyncio).

Wire format (the SDK's ``foxglove.sdk.v1``, as foxglove/ws-protocol's ``foxglove.websocket.v1``
plus playback control): JSON text frames with an ``op``; binary frames start with an opcode
byte, integers little-endian. Server -> client: 1 message data (u32 subscription id, u64 log
time ns, payload), 2 time (u64 ns), 5 playback state (u8 status, u64 current time, f32 speed,
u8 did_seek, u32 length + request id). Client -> server: 3 playback control (u8 command
0 play / 1 pause, f32 speed, u8 had_seek, u64 seek time, u32 length + request id).
"""

from __future__ import annotations

import asyncio
import json
import struct
from dataclasses import dataclass, field

SUBPROTOCOL = "foxglove.sdk.v1"
PLAY, PAUSE = 0, 1
STATUS = {0: "playing", 1: "paused", 2: "buffering", 3: "ended"}


@dataclass
class Received:
    """What a client has received, by subscription topic."""

    server_info: dict = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)  # topic -> advertised channel
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    times: list[int] = field(default_factory=list)
    playback: list[dict] = field(default_factory=list)


class Client:
    """One connection; ``await Client.connect(url)``."""

    def __init__(self, ws) -> None:
        self.ws = ws
        self.got = Received()
        self._subs: dict[int, str] = {}

    @classmethod
    async def connect(cls, url: str, timeout_s: float = 30.0) -> Client:
        from websockets.asyncio.client import connect

        ws = await asyncio.wait_for(connect(url, subprotocols=[SUBPROTOCOL],
                                            max_size=None), timeout_s)
        if ws.subprotocol != SUBPROTOCOL:
            raise AssertionError(f"server chose subprotocol {ws.subprotocol!r}")
        return cls(ws)

    async def wait_advertised(self, topics: list[str], timeout_s: float = 30.0) -> None:
        """Read until serverInfo came and every topic of ``topics`` is advertised."""
        async def loop() -> None:
            while not self.got.server_info or not all(t in self.got.channels for t in topics):
                self._handle(await self.ws.recv())
        await asyncio.wait_for(loop(), timeout_s)

    async def subscribe(self, topics: list[str]) -> None:
        """Subscribe to ``topics`` (one request; subscription ids 1..)."""
        subs = []
        for i, t in enumerate(topics, start=len(self._subs) + 1):
            self._subs[i] = t
            self.got.messages.setdefault(t, [])
            subs.append({"id": i, "channelId": self.got.channels[t]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def playback(self, command: int, speed: float = 1.0, seek_ns: int | None = None,
                       request_id: str = "req") -> None:
        """Send a playback control request."""
        rid = request_id.encode()
        await self.ws.send(struct.pack("<BBfBQI", 3, command, speed, seek_ns is not None,
                                       seek_ns or 0, len(rid)) + rid)

    async def receive_until(self, done, timeout_s: float) -> None:
        """Handle frames until ``done(self.got)`` or the server closes the connection."""
        from websockets.exceptions import ConnectionClosed

        async def loop() -> None:
            try:
                while not done(self.got):
                    self._handle(await self.ws.recv())
            except ConnectionClosed:
                pass
        await asyncio.wait_for(loop(), timeout_s)

    async def close(self) -> None:
        await self.ws.close()

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.got.server_info = msg
            elif msg["op"] == "advertise":
                schemas = {s["id"]: s for s in msg.get("schemas", [])}
                for ch in msg["channels"]:
                    if "schemaId" in ch:  # the v1.1 form: schemas listed separately
                        s = schemas[ch["schemaId"]]
                        ch = {**ch, "schemaName": s["name"], "schemaEncoding": s["encoding"],
                              "schema": s["data"]}
                    self.got.channels[ch["topic"]] = ch
            return
        op = frame[0]
        if op == 1:
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            self.got.messages[self._subs[sub]].append((log_time, bytes(frame[13:])))
        elif op == 2:
            self.got.times.append(struct.unpack_from("<Q", frame, 1)[0])
        elif op == 5:
            status, now, speed, seek, n = struct.unpack_from("<BQfBI", frame, 1)
            rid = bytes(frame[19:19 + n]).decode()
            self.got.playback.append({"status": STATUS.get(status, status), "time": now,
                                      "speed": speed, "did_seek": bool(seek),
                                      "request_id": rid})


def main(argv: list[str] | None = None) -> int:
    """``python -m aps_viz.wsclient URL``: subscribe to every channel, read until the server
    closes, print the messages received per topic and this process's CPU seconds (JSON)."""
    import argparse

    p = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    p.add_argument("url", help="ws://HOST:PORT")
    p.add_argument("--timeout", type=float, default=3600.0, help="seconds to read at most")
    args = p.parse_args(argv)

    async def session() -> Received:
        c = await Client.connect(args.url)
        await c.wait_advertised([])
        await c.receive_until(lambda g: bool(g.channels), timeout_s=30)
        await c.subscribe(sorted(c.got.channels))
        await c.receive_until(lambda g: False, timeout_s=args.timeout)
        return c.got

    import resource

    got = asyncio.run(session())
    ru = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({"messages": {t: len(v) for t, v in got.messages.items()},
                      "cpu_s": ru.ru_utime + ru.ru_stime}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
