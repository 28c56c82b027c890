"""The command line as the tests run it: ``mapval`` in this process, arguments written as a user types them."""

from __future__ import annotations

from mapval_ros.cli import main


def mapval(*args: object) -> None:
    """Run ``mapval ARGS`` (paths and numbers given as they are, made text here); it must succeed."""
    words = [str(a) for a in args]
    code = main(words)
    assert code == 0, f"mapval {' '.join(words)} exited {code}"
