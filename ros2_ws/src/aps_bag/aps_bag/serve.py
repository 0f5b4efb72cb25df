"""``aps-bag serve BAG``: a recorded bag on a Foxglove WebSocket server, with playback control.

The bag's messages go out unchanged (``cdr`` channels with the bag's own ``ros2msg`` schemas,
:mod:`aps_bag.foxglove_server`), each with its recorded log time, in log-time order. The server
advertises the bag's time range, so Foxglove shows a timeline; its play, pause, speed and
seek requests arrive through the SDK's playback-control support and are carried out here:

* playing at speed s, a message of log time t goes out when the wall clock has advanced
  (t - t_ref) / s since the reference point (the last play, seek or speed change at t_ref);
* a seek moves the reference to the requested time and restarts from the first message at
  or after it (did_seek tells the client to drop what it holds);
* at the end the state is Ended; a seek back or play starts again from the beginning.

Playback starts paused (Foxglove sends play) unless ``play=True``.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from .bagfile import BagError, BagMessage, BagReader
from .foxglove_server import SubscriberCount, start

TIME_BROADCAST_S = 0.1  # the server's time is sent at most this often (wall seconds)


class Player:
    """Playback state shared between the SDK's listener thread and the playing loop."""

    def __init__(self, t0: int, t1: int, speed: float, playing: bool) -> None:
        self.t0, self.t1 = t0, t1
        self.cond = threading.Condition()
        self.playing, self.speed = playing, speed
        self.current = t0
        self.seek_to: int | None = None
        self.ended = False
        self.stopped = False
        self._ref = (time.monotonic(), t0)  # (wall, bag time) that map onto each other

    def status(self) -> Any:
        from foxglove.websocket import PlaybackStatus

        if self.ended:
            return PlaybackStatus.Ended
        return PlaybackStatus.Playing if self.playing else PlaybackStatus.Paused

    def state(self, did_seek: bool = False, request_id: str | None = None) -> Any:
        from foxglove.websocket import PlaybackState

        return PlaybackState(status=self.status(), current_time=self.current,
                             playback_speed=self.speed, did_seek=did_seek,
                             request_id=request_id)

    def control(self, command_play: bool, speed: float, seek: int | None) -> bool:
        """Apply a client's request; True if it seeks."""
        with self.cond:
            if seek is not None:
                self.current = min(max(int(seek), self.t0), self.t1)
                self.seek_to, self.ended = self.current, False
            elif command_play and self.ended:  # play at the end: from the start again
                self.current = self.t0
                self.seek_to, self.ended = self.t0, False
            if speed > 0:
                self.speed = float(speed)
            self.playing = command_play
            self._ref = (time.monotonic(), self.current)
            self.cond.notify_all()
            return seek is not None

    def wait_until(self, t: int) -> bool:
        """Block until bag time ``t`` is due (playing). False if a seek or stop came first."""
        with self.cond:
            while not self.stopped and self.seek_to is None:
                if not self.playing:
                    self.cond.wait()
                    continue
                wall0, bag0 = self._ref
                remaining = wall0 + (t - bag0) / 1e9 / self.speed - time.monotonic()
                if remaining <= 0:
                    return True
                self.cond.wait(remaining)
            return False

    def stop(self) -> None:
        with self.cond:
            self.stopped = True
            self.cond.notify_all()


def serve(bag: str, host: str = "127.0.0.1", port: int = 8765, speed: float = 1.0,
          play: bool = False, on_ready: Callable[[Any, BagReader], None] | None = None,
          stop: threading.Event | None = None, log: Callable[[str], None] | None = None) -> int:
    """Serve ``bag`` until ``stop`` is set; returns the number of messages sent."""
    import foxglove
    from foxglove.websocket import Capability

    reader = BagReader(bag)
    t0, t1 = reader.time_range()
    context = foxglove.Context()
    channels = {t.name: foxglove.Channel(
        t.name, schema=foxglove.Schema(name=t.type, encoding="ros2msg",
                                       data=reader.definition(t.type).encode()),
        message_encoding="cdr", context=context) for t in reader.topics.values()}
    player = Player(t0, t1, speed, play)
    say = log or (lambda s: print(s, file=sys.stderr, flush=True))

    class Listener(SubscriberCount):
        def on_playback_control_request(self, req: Any) -> Any:
            from foxglove.websocket import PlaybackCommand

            sought = player.control(req.playback_command == PlaybackCommand.Play,
                                    req.playback_speed, req.seek_time)
            say(f"playback: {'play' if player.playing else 'pause'} x{player.speed:g}"
                + (f", seek to {player.current}" if sought else ""))
            return player.state(did_seek=sought, request_id=req.request_id)

    try:
        server = start(context, host, port, f"aps-bag serve {bag}", Listener(),
                       [Capability.Time], playback_time_range=(t0, t1))
    except RuntimeError as exc:
        raise BagError(f"cannot listen on {host}:{port}: {exc}") from None
    if on_ready is not None:
        on_ready(server, reader)
    stop = stop or threading.Event()
    watcher = threading.Thread(target=lambda: (stop.wait(), player.stop()), daemon=True)
    watcher.start()
    sent = 0
    last_time = 0.0
    try:
        while not player.stopped:
            with player.cond:
                start_at, player.seek_to = player.current, None
            it: Iterator[BagMessage] = reader.messages()
            for m in it:
                if m.log_time < start_at:
                    continue
                if not player.wait_until(m.log_time):
                    break
                channels[m.topic].log(m.data, log_time=m.log_time)
                sent += 1
                with player.cond:
                    player.current = m.log_time
                if time.monotonic() - last_time >= TIME_BROADCAST_S:
                    server.broadcast_time(m.log_time)
                    last_time = time.monotonic()
            else:  # the end of the bag
                with player.cond:
                    player.current, player.ended, player.playing = t1, True, False
                server.broadcast_time(t1)
                server.broadcast_playback_state(player.state())
                say(f"playback: ended ({sent} messages sent)")
                with player.cond:
                    while not player.stopped and player.seek_to is None:
                        player.cond.wait()
    finally:
        server.stop()
    return sent
