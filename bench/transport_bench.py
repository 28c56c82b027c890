"""What a plain subscriber receives from a sender of 2 MiB images with its fixes and headings, per Fast DDS profile.

A sender process publishes 2048×1024 mono8 images, NavSatFix and Imu messages
(reliable, keep last 10, each frame's fix and heading first), like a camera
driver and a GNSS driver in one process, or ``mapval replay``; a receiver process
subscribes to the three (reliable, keep last 10) and counts what arrives, and how
long after its stamp (median and worst). Each side runs with Fast DDS's default
transports (a 512 KiB shared-memory segment) or the shipped
``config/fastdds_localhost.xml`` (16 MiB), in every combination, at each rate.

    python bench/transport_bench.py                   # 5 and 30 Hz, 24 and 96 frames
    python bench/transport_bench.py --rates 30 --frames 300
"""

from __future__ import annotations

import argparse
import array
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mapval_ros.node.transport import PROFILES_VARIABLE  # noqa: E402
from mapval_ros.resources import config_path  # noqa: E402

TOPICS = ("/transport_bench/image", "/transport_bench/fix", "/transport_bench/heading")
#: A participant profile with Fast DDS's built-in transports (UDP and a 512 KiB shared-memory segment).
FASTDDS_DEFAULTS = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="fastdds_defaults" is_default_profile="true"><rtps/></participant>
</profiles>
"""


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


def receive() -> int:
    """Count arrivals per topic, and their delay after the header stamp, until stdin closes; print them as JSON."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image, Imu, NavSatFix

    from mapval_ros.node.teardown import shut_down

    rclpy.init()
    node = rclpy.create_node("transport_bench_receiver")
    delays: dict[str, list[float]] = {topic: [] for topic in TOPICS}

    def counter(topic: str):
        def count(msg) -> None:  # both processes stamp with the system clock of this machine
            delays[topic].append(time.time() - (msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec))

        return count

    for topic, kind in zip(TOPICS, (Image, NavSatFix, Imu), strict=True):
        node.create_subscription(kind, topic, counter(topic), _qos())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print("ready", flush=True)
    sys.stdin.read()  # the sender has gone
    executor.shutdown()
    spinner.join(timeout=5.0)
    print(
        json.dumps(
            {
                topic.rsplit("/", 1)[1]: [len(d), 1e3 * float(np.median(d)) if d else None, 1e3 * max(d) if d else None]
                for topic, d in delays.items()
            }
        ),
        flush=True,
    )
    shut_down(node)
    return 0


def send(rate: float, frames: int) -> int:
    """Wait for the receiver, publish ``frames`` frames at ``rate``, wait (bounded) for acknowledgements."""
    import rclpy
    from rclpy.duration import Duration
    from sensor_msgs.msg import Image, Imu, NavSatFix, NavSatStatus

    from mapval_ros.node.teardown import shut_down

    rclpy.init()
    node = rclpy.create_node("transport_bench_sender")
    pubs = [
        node.create_publisher(kind, topic, _qos()) for topic, kind in zip(TOPICS, (Image, NavSatFix, Imu), strict=True)
    ]
    deadline = time.monotonic() + 30.0
    while not all(p.get_subscription_count() > 0 for p in pubs):
        if time.monotonic() > deadline:
            raise SystemExit("no receiver within 30 s")
        time.sleep(0.02)
    image = Image(height=1024, width=2048, encoding="mono8", step=2048)
    image.data = array.array("B", bytes(2048 * 1024))
    fix = NavSatFix(latitude=49.87, longitude=8.65)
    fix.status.status = NavSatStatus.STATUS_FIX
    heading = Imu()
    heading.orientation.w = 1.0
    start = time.monotonic()
    pause = threading.Event()
    for i in range(frames):
        pause.wait(max(0.0, start + i / rate - time.monotonic()))
        stamp = node.get_clock().now().to_msg()
        for msg, pub in ((fix, pubs[1]), (heading, pubs[2]), (image, pubs[0])):
            msg.header.stamp = stamp
            pub.publish(msg)
    for pub in pubs:
        pub.wait_for_all_acked(Duration(seconds=5.0))
    shut_down(node)
    return 0


def bench_env() -> dict[str, str]:
    """The environment of a bench's ROS processes: discovery on this machine only, unbuffered logs, and a domain
    of the run's own unless one is set (two benches at once do not see each other's nodes)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    return env


def profile_env(kind: str, work: Path) -> dict[str, str]:
    env = bench_env()
    if kind == "default":
        env[PROFILES_VARIABLE] = str(work / "fastdds_defaults.xml")
    else:
        env[PROFILES_VARIABLE] = str(config_path("fastdds_localhost.xml"))
    return env


def one_run(sender: str, receiver: str, rate: float, frames: int, work: Path) -> dict:
    script = str(Path(__file__).resolve())
    recv = subprocess.Popen(
        [sys.executable, script, "--role", "receive"],
        env=profile_env(receiver, work),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert recv.stdout.readline().strip() == "ready"
        subprocess.run(
            [sys.executable, script, "--role", "send", "--rates", str(rate), "--frames", str(frames)],
            env=profile_env(sender, work),
            check=True,
            timeout=120,
        )
        out, _ = recv.communicate("", timeout=60)  # the sender has left: the receiver may
    finally:
        if recv.poll() is None:
            recv.kill()
    got = json.loads(out.strip().splitlines()[-1])
    return {
        "sender": sender,
        "receiver": receiver,
        "rate_hz": rate,
        "frames": frames,
        **{f"{name}_received": n for name, (n, _, _) in got.items()},
        **{f"{name}_delay_p50_max_ms": [p50, worst] for name, (_, p50, worst) in got.items()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--role", choices=("send", "receive"), help=argparse.SUPPRESS)
    parser.add_argument("--rates", type=float, nargs="+", default=[5.0, 30.0])
    parser.add_argument("--frames", type=int, nargs="+", help="frames per rate (default: 24 at 5 Hz, 96 at 30 Hz)")
    args = parser.parse_args()
    if args.role == "receive":
        return receive()
    if args.role == "send":
        return send(args.rates[0], args.frames[0])
    frames = args.frames or [24 if rate <= 5 else 96 for rate in args.rates]
    if len(frames) != len(args.rates):
        parser.error(f"--frames gives {len(frames)} counts for {len(args.rates)} rates")
    with tempfile.TemporaryDirectory(prefix="transport_bench_") as tmp:
        work = Path(tmp)
        (work / "fastdds_defaults.xml").write_text(FASTDDS_DEFAULTS)
        print(json.dumps({"load": os.getloadavg()}), flush=True)
        for rate, n in zip(args.rates, frames, strict=True):
            for sender in ("default", "shipped"):
                for receiver in ("default", "shipped"):
                    print(json.dumps(one_run(sender, receiver, rate, n, work)), flush=True)
        print(json.dumps({"load": os.getloadavg()}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
