"""The node and the replayer run with the shipped 16 MiB shared-memory segment unless the user chose a profile.

Checked on the running processes themselves: the Fast DDS segments they have mapped (``/proc/PID/maps``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from _node_probe import ros_env
from _paths import PROJECT_ROOT
from _waiting import wait_until
from mapval_ros.node.transport import PROFILES_VARIABLE, use_shipped_profile
from mapval_ros.resources import config_path
from mapval_ros.synth.town import write_town

SHIPPED_SEGMENT = 16 * 1024 * 1024
USER_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor><transport_id>user_shm</transport_id><type>SHM</type>
      <segment_size>4194304</segment_size></transport_descriptor>
    <transport_descriptor><transport_id>user_udp</transport_id><type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList></transport_descriptor>
  </transport_descriptors>
  <participant profile_name="user" is_default_profile="true">
    <rtps><userTransports><transport_id>user_shm</transport_id><transport_id>user_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports></rtps>
  </participant>
</profiles>
"""


def _mapped_segments(pid: int) -> set[int]:
    """Sizes of the Fast DDS data segments (/dev/shm/fastrtps_<id>) the process has mapped."""
    try:
        lines = Path(f"/proc/{pid}/maps").read_text().splitlines()
    except OSError:
        return set()
    sizes = set()
    for path in {line.split()[-1] for line in lines if "/dev/shm/fastrtps_" in line}:
        name = Path(path).name
        if name.startswith("fastrtps_port") or name.endswith("_el"):
            continue
        try:
            sizes.add(os.path.getsize(path))
        except OSError:
            pass
    return sizes


def segment_sizes(proc: subprocess.Popen) -> set[int]:
    """The sizes of the Fast DDS data segments the running process has mapped, once it has any."""
    wait_until(lambda: _mapped_segments(proc.pid), "a Fast DDS segment mapped", process=proc)
    return _mapped_segments(proc.pid)  # mapped once, they stay mapped while it runs


def environment(profile: Path | None) -> dict[str, str]:
    env = ros_env()
    env.pop(PROFILES_VARIABLE, None)
    if profile is not None:
        env[PROFILES_VARIABLE] = str(profile)
    return env


def run_and_look(args: list[str], env: dict[str, str], log: Path, started: str = "") -> set[int]:
    """Start ``mapval ARGS``, read its segments, stop it with SIGINT once its log shows ``started``."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "mapval_ros", *args], env=env, stdout=log.open("w"), stderr=subprocess.STDOUT
    )
    try:
        sizes = segment_sizes(proc)
        wait_until(lambda: started in log.read_text(), f"{started!r} in the log", process=proc)
        return sizes
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        assert proc.returncode in (0, 130), log.read_text()


@pytest.fixture(scope="module")
def bag() -> Path:
    found = sorted((PROJECT_ROOT / "bags").rglob("metadata.yaml"))
    if not found:
        pytest.skip("no sample bag in bags/")
    return found[0].parent


def test_use_shipped_profile_keeps_the_users_choice() -> None:
    env: dict[str, str] = {}
    assert use_shipped_profile(env) == str(config_path("fastdds_localhost.xml")) == env[PROFILES_VARIABLE]
    mine = {PROFILES_VARIABLE: "/etc/my_profile.xml"}
    assert use_shipped_profile(mine) == "/etc/my_profile.xml"


@pytest.mark.parametrize("command", ["node", "replay"])
def test_node_and_replay_use_the_shipped_segment_unasked_and_the_users_when_set(
    command: str, bag: Path, tmp_path: Path
) -> None:
    args = (
        ["node", "--map", str(write_town(tmp_path / "town.osm"))]
        if command == "node"
        else ["replay", str(bag), "--wait-for-subscribers", "1", "--wait-timeout", "30"]
    )
    started = "validating" if command == "node" else ""
    log = tmp_path / "log.txt"
    assert any(size >= SHIPPED_SEGMENT for size in run_and_look(args, environment(None), log, started))
    profile = tmp_path / "user_profile.xml"
    profile.write_text(USER_PROFILE)
    sizes = run_and_look(args, environment(profile), log, started)
    assert all(size < SHIPPED_SEGMENT for size in sizes) and any(size >= 4 * 1024 * 1024 for size in sizes), sizes
