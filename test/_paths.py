"""Where the project and the real test data are, for the tests and their helpers (conftest has the fixtures)."""

from __future__ import annotations

from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parent.parent
#: ``../shared/data`` beside the project: real third-party material (the ``shared_data`` fixture skips without it).
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"
