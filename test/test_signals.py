"""A run's stop on SIGINT/SIGTERM: the first signal is a flag, a second one interrupts."""

from __future__ import annotations

import os
import signal

import pytest

from mapval_ros.signals import StopSignals


def test_stop_signals_become_a_flag_and_a_second_one_interrupts():
    with StopSignals() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.received == signal.SIGTERM and stop.exit_code == 143 and stop.name == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
