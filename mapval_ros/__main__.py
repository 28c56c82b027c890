"""``python -m mapval_ros`` is the ``mapval`` command."""

import signal
import sys

# Ctrl-C is held back from here until the commands are imported (``cli.main`` lets it through).
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})

from .cli import main  # noqa: E402

sys.exit(main())
