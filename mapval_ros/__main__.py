"""``python -m mapval_ros`` is the ``mapval`` command."""
import sys

from .cli import main

sys.exit(main())
