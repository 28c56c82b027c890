"""Test-only: hold a command at a named phase of its work, so that a test can interrupt it exactly there.

Not for users, and inert for them. A test that sends Ctrl-C "while the command is
starting" cannot tell from outside when that is: a signal sent after a guessed
delay hits another phase, or the end, on a faster or a busier machine. With
``MAPVAL_TEST_PHASE=<name>`` in its environment, a command reaching
:func:`phase` ``name`` writes ``MAPVAL_TEST_PHASE reached: <name>`` on stderr and waits
there until a signal comes, which then takes effect as if it had come at that
moment. Without the variable, :func:`phase` returns at once.
"""

from __future__ import annotations

import os
import signal
import sys

#: The environment variable naming the phase to hold.
VARIABLE = "MAPVAL_TEST_PHASE"
#: The line written on stderr when the held phase is reached, before its name.
ANNOUNCE = "MAPVAL_TEST_PHASE reached: "


def phase(name: str) -> None:
    """Under ``MAPVAL_TEST_PHASE=name``, announce the phase and wait for a signal; else nothing."""
    if os.environ.get(VARIABLE) != name:
        return
    if signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, ()):  # the caller holds Ctrl-C back here
        print(ANNOUNCE + name, file=sys.stderr, flush=True)
        signal.raise_signal(signal.sigwait({signal.SIGINT}))  # pending again, as a Ctrl-C that came now
        return
    # The signal's handler writes to the wakeup fd on whichever thread the signal lands, so none is missed.
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    previous = signal.set_wakeup_fd(write_end)
    try:
        print(ANNOUNCE + name, file=sys.stderr, flush=True)
        os.read(read_end, 1)  # the handler runs here (KeyboardInterrupt, or a flag set by StopSignals)
    finally:
        signal.set_wakeup_fd(previous)
        os.close(read_end)
        os.close(write_end)
