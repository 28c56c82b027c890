"""Property tests: a mutated .mcap or metadata.yaml is read to the end or refused in one line, never played damaged.

Mutations are what real files suffer: flipped bytes (biased towards the
file's head and its summary, where a flip changes a length or an offset),
8-byte values overwritten (a flipped length or offset), zeroed runs,
duplicated blocks and truncations; for metadata.yaml, edited, dropped,
repeated and truncated lines. The properties: reading ends in success or in
one BagReadError whose text is one line; every message played is a message
of the original bag (CRCs keep damaged data out); and, through the real
``mapval replay`` command, exit 0 or 2 with at most two lines on stderr.
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _datasets import make_dataset
from _mutants import mutate_mcap, mutate_metadata_yaml
from mapval_ros.bag.convert import convert
from mapval_ros.bag.metadata import BagReadError
from mapval_ros.bag.options import ConvertOptions
from mapval_ros.bag.reader import BagReader

SETTINGS = dict(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


class Original(NamedTuple):
    """The .mcap and metadata.yaml bytes of a bag, and its messages."""

    mcap: bytes
    metadata: bytes
    messages: set

    def __repr__(self) -> str:  # what Hypothesis prints of a failing example: not megabytes
        return f"Original({len(self.mcap)} + {len(self.metadata)} bytes)"


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> Original:
    """A 2-frame bag with image chunks."""
    root = tmp_path_factory.mktemp("fuzz")
    make_dataset(root / "cs", frames=2, size=(1024, 512))
    convert(root / "cs", ConvertOptions(out=root / "bags", predictions=root / "cs" / "predictions"), progress=False)
    bag = root / "bags" / "testcity"
    return Original((bag / "testcity.mcap").read_bytes(), (bag / "metadata.yaml").read_bytes(), set(_read(bag)))


def _read(bag: Path) -> list[tuple[str, int, bytes]]:
    reader = BagReader(bag)
    messages = [(c.topic, ns, bytes(data)) for c, ns, data in reader.messages(reader.connections, reader.start_time)]
    assert "\n" not in reader.disagreements and "\n" not in reader.damage.first_reason
    return messages


def _bag(folder: Path, mcap: bytes, metadata: bytes) -> Path:
    bag = folder / "testcity"
    bag.mkdir()
    (bag / "testcity.mcap").write_bytes(mcap)
    (bag / "metadata.yaml").write_bytes(metadata)
    return bag


def _check(bag: Path, original_messages: set) -> None:
    try:
        messages = _read(bag)
    except BagReadError as exc:
        assert "\n" not in str(exc)
        return
    assert set(messages) <= original_messages


SEEDS = st.integers(0, 2**32 - 1)


@settings(max_examples=150, **SETTINGS)
@given(seed=SEEDS)
def test_a_mutated_mcap_is_read_or_refused_never_played_damaged(original, seed) -> None:
    mutant, _ = mutate_mcap(original.mcap, random.Random(seed))
    with tempfile.TemporaryDirectory() as folder:
        _check(_bag(Path(folder), mutant, original.metadata), original.messages)


@settings(max_examples=150, **SETTINGS)
@given(seed=SEEDS)
def test_a_mutated_metadata_yaml_is_read_or_refused(original, seed) -> None:
    mutant, _ = mutate_metadata_yaml(original.metadata, random.Random(seed))
    with tempfile.TemporaryDirectory() as folder:
        _check(_bag(Path(folder), original.mcap, mutant), original.messages)


@settings(max_examples=8, **SETTINGS)
@given(seed=SEEDS, which=st.booleans())
def test_mapval_replay_on_mutants_exits_0_or_2_in_at_most_two_lines(original, seed, which) -> None:
    """The command as a user runs it (a real process with ROS), on both kinds of mutants."""
    mcap, metadata = original.mcap, original.metadata
    if which:
        mcap, _ = mutate_mcap(mcap, random.Random(seed))
    else:
        metadata, _ = mutate_metadata_yaml(metadata, random.Random(seed))
    with tempfile.TemporaryDirectory() as folder:
        bag = _bag(Path(folder), mcap, metadata)
        result = subprocess.run(
            [sys.executable, "-m", "mapval_ros", "replay", str(bag), "--rate", "1000"],
            capture_output=True,
            text=True,
            timeout=120,
            env=dict(os.environ),
        )
    assert result.returncode in (0, 2), result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.splitlines()) <= 2, result.stderr
