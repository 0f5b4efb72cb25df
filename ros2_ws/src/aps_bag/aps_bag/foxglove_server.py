"""Foxglove WebSocket server pieces shared by the live bridge (aps_viz) and ``aps-bag serve``.

The server is the Foxglove SDK's (``foxglove-sdk``: the ``foxglove.sdk.v1`` WebSocket
subprotocol). Graph topics are served as they travel in ROS: ``cdr`` messages with the
complete ``ros2msg`` schema of :func:`aps_bag.msgdefs.message_definition` (what rosbag2 and
foxglove_bridge advertise), so Foxglove decodes them without any ROS installation.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from . import msgdefs

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: Outgoing messages buffered per client before the SDK drops the oldest: large enough for a
#: lockstep day of every topic to reach a client that reads promptly.
BACKLOG = 1 << 16


def ros2msg_schema(msgtype: str) -> Any:
    """The Foxglove schema of a ROS message type: its complete ``ros2msg`` definition."""
    import foxglove

    return foxglove.Schema(name=msgdefs.normalize(msgtype), encoding="ros2msg",
                           data=msgdefs.message_definition(msgtype).encode())


def cdr_channels(context: Any, topics: Iterable[tuple[str, str]]) -> dict[str, Any]:
    """A ``cdr`` channel per (topic, type) in ``context``."""
    import foxglove

    return {topic: foxglove.Channel(topic, schema=ros2msg_schema(typ), message_encoding="cdr",
                                    context=context)
            for topic, typ in topics}


class SubscriberCount:
    """Which clients are subscribed to which channels (the SDK's listener callbacks run on
    its own thread, hence the lock)."""

    def __init__(self, on_change: Callable[[], None] | None = None) -> None:
        """``on_change``: called (on the SDK's thread) after every subscribe/unsubscribe."""
        self._lock = threading.Lock()
        self._subs: dict[int, set[int]] = {}
        self._new: set[int] = set()  # channels with a subscriber not yet served in full
        self._on_change = on_change

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._subs.setdefault(client.id, set()).add(channel.id)
            self._new.add(channel.id)
        if self._on_change is not None:
            self._on_change()

    def new_subscriber(self, channel_id: int) -> bool:
        """True once after a client subscribed to the channel (it needs a full state)."""
        with self._lock:
            if channel_id in self._new:
                self._new.discard(channel_id)
                return True
            return False

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            s = self._subs.get(client.id, set())
            s.discard(channel.id)
            if not s:
                self._subs.pop(client.id, None)
        if self._on_change is not None:
            self._on_change()

    def clients(self) -> int:
        """Clients subscribed to at least one channel."""
        with self._lock:
            return len(self._subs)


def start(context: Any, host: str, port: int, name: str, listener: Any = None,
          capabilities: list | None = None,
          playback_time_range: tuple[int, int] | None = None) -> Any:
    """Start the SDK's WebSocket server for ``context``; ``port`` 0 picks a free one (the
    server's ``port`` tells which). Raises OSError-like RuntimeError when it cannot bind."""
    import foxglove

    return foxglove.start_server(name=name, host=host, port=port, context=context,
                                 server_listener=listener, capabilities=capabilities,
                                 supported_encodings=["cdr", "json"],
                                 playback_time_range=playback_time_range,
                                 message_backlog_size=BACKLOG)


def write_port_file(path: str, port: int) -> None:
    """Write the listening port to ``path`` (atomically: a reader sees all of it or none)."""
    p = Path(path)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(f"{port}\n")
    tmp.replace(p)
