"""Runs that stop between items on SIGINT/SIGTERM, so what they write is whole.

:class:`StopSignals` turns SIGINT and SIGTERM into a flag a run's loop checks
between items (:class:`~mapval_ros.dataset.frame_loop.FrameLoop`, the study): the
item in progress is finished and only complete items are ever written; the run
then decides to keep what is done (and says so) or not. A second signal
interrupts at once, for a user who does not want to wait.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any

from .phases import phase

#: What ``signal.signal`` takes and returns: a handler, SIG_DFL/SIG_IGN, or None (set outside Python).
_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None


class StopSignals:
    """While active (a context manager, main thread only), SIGINT and SIGTERM set :attr:`received` instead of stopping.

    A second signal raises KeyboardInterrupt at once. Outside the main thread
    (where Python cannot install handlers) it does nothing and signals act as usual.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, _Handler] = {}

    @property
    def name(self) -> str:
        return signal.Signals(self.received).name if self.received is not None else ""

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process ended by it."""
        return 128 + int(self.received or 0)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signum

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
            phase("stop_signals")
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
