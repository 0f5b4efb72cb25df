"""SIGINT and SIGTERM of ``aps-run`` / ``aps-start`` as a flag the harness loop checks.

Python's default SIGINT raises KeyboardInterrupt wherever the main thread is (a traceback,
no summary) and SIGTERM kills the process outright (no summary, nodes left to their parent
death signal). With :class:`StopSignals` installed the first signal only records its number;
the harness (:func:`aps_bringup.harness.run`) sees it within one spin (50 ms), stops every
node, writes ``summary.json`` marked ``interrupted`` and the CLI exits 128 + the signal
number (130, 143). A second signal while it does so changes nothing.
"""

from __future__ import annotations

import signal
from types import FrameType
from typing import Any, Self

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """Context manager: while active, SIGINT/SIGTERM set :attr:`signum` (the first one)."""

    def __init__(self) -> None:
        self.signum = 0
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, _frame: FrameType | None) -> None:
        if not self.signum:
            self.signum = signum

    def __enter__(self) -> Self:
        for sig in STOP_SIGNALS:
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    @property
    def exit_code(self) -> int:
        """What the CLI exits with after the signal (128 + its number)."""
        return 128 + self.signum
