"""The converter's worker processes: a pipe each, jobs dealt round-robin, results taken in submission order.

Why not ``multiprocessing.Pool``:

- a Pool replaces a worker that dies, without end. A worker dies at start when
  the calling script has no ``if __name__ == "__main__":`` guard (every worker
  re-runs the script, which starts a conversion of its own); with a Pool that
  is an endless loop of new workers, each re-running whatever the script does
  first (here it once filled a disk with a script's scratch datasets). Here a
  dead worker is an error that says why;
- a Pool passes every task and every result through two helper threads; here a
  frame costs one ``send`` and one ``recv`` on a pipe (the pixels themselves
  travel through shared memory, see ``convert``).

Frames of one dataset cost about the same to decode, so dealing them
round-robin keeps every worker busy without a scheduler.

Ctrl-C is the parent's: SIGINT is blocked while the workers (and the
forkserver, which starts with the first of them) come up, because a Ctrl-C
reaches every process of the terminal's process group, and a forkserver or
worker still importing would die of it with a traceback of its own; a
blocked signal is inherited, so they start with it blocked and then ignore
it, and the parent takes a pending Ctrl-C as soon as they are up. The
resource tracker is started before that: starting it unblocks SIGINT.
"""

from __future__ import annotations

import signal
from collections import deque
from collections.abc import Callable
from multiprocessing import forkserver, resource_tracker
from multiprocessing.connection import Connection
from multiprocessing.context import ForkContext, ForkServerContext, SpawnContext
from typing import Any

from ..errors import MapvalError


class WorkerError(MapvalError):
    """A worker process died or could not start."""


def _serve(conn: Connection, initializer: Callable[..., None], initargs: tuple) -> None:
    """A worker's loop: run each (function, args) received and send back (ok, result or exception)."""
    initializer(*initargs)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        function, args = task
        try:
            reply = (True, function(*args))
        except Exception as exc:  # noqa: BLE001 - sent to the parent, which raises it in the caller's context
            reply = (False, exc)
        try:
            conn.send(reply)
        except Exception as exc:  # noqa: BLE001 - an exception that cannot be pickled
            conn.send((False, RuntimeError(f"{type(exc).__name__}: {exc}")))


class OrderedWorkers:
    """``count`` processes of ``context``; :meth:`submit` deals jobs out, :meth:`result` returns them in order."""

    def __init__(
        self,
        context: ForkContext | ForkServerContext | SpawnContext,
        count: int,
        initializer: Callable[..., None],
        initargs: tuple = (),
    ) -> None:
        self._processes = []
        self._conns = []
        self._pending: deque[int] = deque()
        self._submitted = 0
        try:
            if context.get_start_method() != "fork":
                resource_tracker.ensure_running()
            blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            try:
                for k in range(count):
                    parent_end, child_end = context.Pipe()
                    process = context.Process(
                        target=_serve, args=(child_end, initializer, initargs), name=f"mapval-convert-{k}", daemon=True
                    )
                    process.start()
                    child_end.close()  # so that the worker's death reads as end-of-file here
                    self._processes.append(process)
                    self._conns.append(parent_end)
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        except BaseException:
            self.terminate()
            raise

    def submit(self, function: Callable[..., Any], *args: Any) -> None:
        k = self._submitted % len(self._conns)
        try:
            self._conns[k].send((function, args))
        except (BrokenPipeError, ConnectionResetError, EOFError):
            raise self._died(k) from None
        self._pending.append(k)
        self._submitted += 1

    def result(self) -> Any:
        """The result of the oldest job not yet returned; its exception if it raised one."""
        k = self._pending.popleft()
        try:
            ok, value = self._conns[k].recv()
        except (EOFError, ConnectionResetError):
            raise self._died(k) from None
        if not ok:
            raise value
        return value

    def _died(self, k: int) -> WorkerError:
        process = self._processes[k]
        process.join(timeout=1.0)
        return WorkerError(
            f"converter worker {process.name} died (exit code {process.exitcode}). If convert() is called from a "
            'script, the script must guard its entry point with `if __name__ == "__main__":` (workers import it)'
        )

    def close(self) -> None:
        """Let the workers finish and exit."""
        for conn in self._conns:
            try:
                conn.send(None)
            except OSError:
                pass
        for process in self._processes:
            process.join(timeout=5.0)
        self.terminate()

    def terminate(self) -> None:
        """Stop the workers now (an error or Ctrl-C in the parent)."""
        for process in self._processes:
            if process.is_alive():
                process.terminate()
        for process in self._processes:
            process.join()
        for conn in self._conns:
            conn.close()
        self._processes, self._conns = [], []


def stop_helpers() -> None:
    """Stop the forkserver and the resource tracker that the workers started, and wait for them.

    Each would notice its parent's exit and leave by itself, but only after it: the command would
    have returned with its helpers still running. Their ``_stop`` closes the pipe each reads and
    waits for the process (CPython's own tests stop them so); a later pool starts them anew.
    """
    forkserver._forkserver._stop()  # type: ignore[attr-defined]
    resource_tracker._resource_tracker._stop()  # type: ignore[attr-defined]
