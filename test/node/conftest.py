"""Shared set-up of the node tests."""

from __future__ import annotations

import pytest

from _node_probe import TownFrames


@pytest.fixture(scope="module")
def town_frames(tmp_path_factory: pytest.TempPathFactory) -> TownFrames:
    """One frame of the synthetic town and its map, made again for each module (each starts a node of its own)."""
    return TownFrames(tmp_path_factory.mktemp("town"), count=1)
