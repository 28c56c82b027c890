"""The Fast DDS profile every ROS process of ours runs with, unless the user chose one.

Fast DDS's default shared-memory segment is 512 KiB, smaller than one 2048×1024
mask (2 MiB). A *sender* of such images with that segment loses samples, its own
small ones (fixes, headings) too: reliable QoS repairs them a heartbeat later, or
they never come. The shipped ``config/fastdds_localhost.xml`` sets a 16 MiB segment
(UDP on the loopback interface stays for discovery and as the fallback). The node
(which sends 6 MiB overlays), the replayer and the demo set it for themselves
before ROS starts, so no user has to know; a user's own
``FASTRTPS_DEFAULT_PROFILES_FILE`` is left as it is.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

from ..resources import config_path

PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
PROFILE_FILE = "fastdds_localhost.xml"


def use_shipped_profile(env: MutableMapping[str, str] | None = None) -> str:
    """Point ``env`` (this process's environment by default) at the shipped profile unless it names one.

    Call it before ``rclpy.init``: Fast DDS reads the variable when the first participant is made.
    Returns the profile file in use.
    """
    env = os.environ if env is None else env
    if not env.get(PROFILES_VARIABLE):
        env[PROFILES_VARIABLE] = str(config_path(PROFILE_FILE))
    return env[PROFILES_VARIABLE]
