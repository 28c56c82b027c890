"""Where a frame's latency goes in the validator node, stage by stage, under ``node_bench.py``'s drive.

The bench process publishes ``node_bench.py``'s drive (2048×1024 mono8, fix, heading and camera_info with each
frame, a new pose every frame) to the validator and to the no-op node, each in its own process, alternating
rounds. Each node runs under this script (``--as-node``), which wraps the functions on a frame's path before the
node starts and stamps each frame's passage through them on the monotonic clock (the bench's too: one clock for
the three processes). At the end each node writes its stamps; this process prints, per stage, the p50 / p90 /
p99 of the time from the stage before, and the worker's thread CPU beside its wall time (wall above CPU is
waiting: for the GIL, or for a core). The nodes run the code of the checkout this script is in (copy it into
another checkout to time that one); nothing of the timing stays in the node.

Stages: ``publish`` (the bench, just before the segmentation's publish) → ``take`` (the executor's wake has
reached the segmentation: its take starts) → ``callback`` (the message taken and converted) → ``put`` (queued)
→ ``taken`` (the worker has it) → ``labels`` → ``pose`` → ``tile`` (with the coverage check) → ``warped`` (the
labels to the BEV grid) → ``rastered`` (the map at the pose) → ``scored`` → ``named`` (the roads of the errors,
on a frame below a warn threshold: every frame of this drive) → ``validated`` → ``judged`` → ``counters``
(overlays published, counters added) → ``inputs`` (the inputs status) → ``serialised`` → ``published`` (when
``publish`` returns: it may return after the probe has the message) → ``arrived`` (the bench's /diagnostics
callback). The no-op's stages: ``callback`` (its take is rclpy's executor's) → ``published`` → ``arrived``.

    python bench/node_path.py --seconds 30                 # 30 Hz, 3 rounds of 10 s each node
    python bench/node_path.py --seconds 30 --overlays      # with both overlays subscribed
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import struct
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

STAGES = ("take", "callback", "put", "taken", "labels", "pose", "tile", "warped", "rastered", "scored", "named")
STAGES += ("validated", "judged", "counters")
STAGES += ("inputs", "serialised", "published")
NOOP_STAGES = ("callback", "published")
RATE_HZ = 30.0


class Stamps:
    """The node side: per frame (its header stamp), the monotonic time it passed each stage."""

    def __init__(self) -> None:
        self.frames: dict[str, dict[str, float]] = defaultdict(dict)
        self.local = threading.local()
        self.take_started = 0.0

    def mark(self, key: str, stage: str) -> None:
        self.frames[key][stage] = time.monotonic()

    def current(self, stage: str) -> None:
        """A stage of the frame the worker (this thread) is on."""
        key = getattr(self.local, "key", None)
        if key is not None:
            self.frames[key][stage] = time.monotonic()


def stamp_key(stamp) -> str:
    return f"{stamp.sec}.{stamp.nanosec:09d}"


def cdr_stamp_key(payload: bytes) -> str:
    """The key of a serialised message whose first field is its header's stamp (little-endian CDR): the validator
    publishes its DiagnosticArray as bytes (node/diagnostics.py)."""
    sec, nanosec = struct.unpack_from("<iI", payload, 4)
    return f"{sec}.{nanosec:09d}"


def wrap_after(owner, name: str, stamps: Stamps, stage: str) -> None:
    """``owner.name`` marks ``stage`` of the worker's frame when it returns."""
    inner = getattr(owner, name)

    def wrapped(*args, **kwargs):
        result = inner(*args, **kwargs)
        stamps.current(stage)
        return result

    setattr(owner, name, wrapped)


def wrap_receipt(stamps: Stamps) -> None:
    """The executor's take of a subscription, and the segmentation's callback, in the validator and the no-op."""
    import rclpy.node

    from mapval_ros.node import executor

    take = executor._DIRECT["subscription"]

    def timed_take(sub) -> None:
        stamps.take_started = time.monotonic()
        take(sub)

    executor._DIRECT["subscription"] = timed_take
    create = rclpy.node.Node.create_subscription

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        if topic == "segmentation":
            inner = callback

            def callback(msg):
                key = stamp_key(msg.header.stamp)
                stamps.frames[key]["take"] = stamps.take_started
                stamps.mark(key, "callback")
                inner(msg)
                stamps.mark(key, "put")

        return create(self, msg_type, topic, callback, *args, **kwargs)

    rclpy.node.Node.create_subscription = create_subscription


def wrap_worker(stamps: Stamps) -> None:
    """The worker's stages, each marked when its function returns."""
    from mapval_ros.node import diagnostics, validator
    from mapval_ros.runtime import frame, step
    from mapval_ros.validation import validator as core

    take = validator.Mailbox.take

    def timed_mailbox_take(self, timeout):
        arrival = take(self, timeout)
        if arrival is not None:
            stamps.local.key = stamp_key(arrival.msg.header.stamp)
            stamps.current("taken")
            stamps.frames[stamps.local.key]["cpu_taken"] = time.thread_time()
        return arrival

    validator.Mailbox.take = timed_mailbox_take
    for name, stage in (("frame_labels", "labels"), ("frame_pose", "pose"), ("frame_tile", "tile")):
        wrap_after(step, name, stamps, stage)
    for name, stage in (("bev_frame", "warped"), ("_at_pose", "rastered"), ("validate", "scored")):
        wrap_after(core.FrameValidator, name, stamps, stage)
    wrap_after(core.FrameValidator, "attribute", stamps, "named")
    wrap_after(frame.FrameProcessor, "validate", stamps, "validated")
    wrap_after(validator, "judge", stamps, "judged")
    wrap_after(validator, "add_counters", stamps, "counters")
    wrap_after(validator.ValidatorNode, "_inputs_status", stamps, "inputs")
    wrap_after(diagnostics.ArrayWriter, "array", stamps, "serialised")
    import rclpy.publisher

    publish = rclpy.publisher.Publisher.publish

    def timed_publish(self, msg):
        publish(self, msg)
        if isinstance(msg, bytes) and threading.current_thread().name == "mapval-validate":
            key = cdr_stamp_key(msg)
            stamps.mark(key, "published")
            stamps.frames[key]["cpu_published"] = time.thread_time()

    rclpy.publisher.Publisher.publish = timed_publish


def wrap_noop_publish(stamps: Stamps) -> None:
    import rclpy.publisher

    publish = rclpy.publisher.Publisher.publish

    def timed_publish(self, msg):
        publish(self, msg)
        if hasattr(msg, "status"):
            stamps.mark(stamp_key(msg.header.stamp), "published")

    rclpy.publisher.Publisher.publish = timed_publish


def as_node(out: Path, kind: str, argv: list[str]) -> int:
    """Run the validator (``mapval node``) or the no-op with the stages wrapped; their stamps to ``out`` at exit.

    The no-op spins on rclpy's own executor, as in ``node_bench.py``: its take is not stamped."""
    stamps = Stamps()
    wrap_receipt(stamps)
    sys.argv = [sys.argv[0], *argv]
    if kind == "validator":
        wrap_worker(stamps)
        from mapval_ros.node.main import main as node_main

        code = node_main(sys.argv)
    else:
        wrap_noop_publish(stamps)
        import noop_node

        code = noop_node.main()
    out.write_text(json.dumps(stamps.frames))
    return code


def percentiles(values: list[float]) -> str:
    if not values:
        return "-"
    p50, p90, p99 = np.percentile(values, [50, 90, 99])
    return f"{p50:7.3f} {p90:7.3f} {p99:7.3f}"


def report(name: str, stages: tuple[str, ...], frames: dict[str, dict[str, float]], sent: dict, arrived: dict) -> dict:
    """Per stage, the ms from the stage before (p50 / p90 / p99) over the frames that passed every stage."""
    chain = ("publish", *stages, "arrived")
    rows = []
    for key, sent_at in sent.items():
        marks = frames.get(key)
        if marks is None or key not in arrived or not all(s in marks for s in stages):
            continue
        rows.append({"publish": sent_at, **marks, "arrived": arrived[key]})
    print(f"\n{name}: {len(rows)} of {len(sent)} frames with every stage; ms from the stage before, p50 p90 p99")
    figures = {}
    for before, stage in zip(chain[:-1], chain[1:], strict=True):
        deltas = [1e3 * (r[stage] - r[before]) for r in rows]
        figures[stage] = [float(v) for v in np.percentile(deltas, [50, 90, 99])] if deltas else []
        print(f"  {before:>10} → {stage:<10} {percentiles(deltas)}")
    print(f"  {'publish':>10} → {'arrived':<10} {percentiles([1e3 * (r['arrived'] - r['publish']) for r in rows])}")
    if rows and "cpu_taken" in rows[0]:
        wall = [1e3 * (r["published"] - r["taken"]) for r in rows]
        cpu = [1e3 * (r["cpu_published"] - r["cpu_taken"]) for r in rows]
        print(f"  worker taken → published: wall {percentiles(wall)}, thread CPU {percentiles(cpu)}")
        figures["worker_wall"], figures["worker_cpu"] = percentiles(wall), percentiles(cpu)
    return figures


def drive(args: argparse.Namespace, work: Path, env: dict) -> dict:
    """Start both nodes under this script, drive them alternating; the bench's send and arrival times by node."""
    from node_bench import (
        COVERAGE_RADIUS_M,
        DEFAULT_TILE_RADIUS_M,
        NOOP_ANSWER,
        VALIDATION,
        VIEW_RADIUS_M,
        Bench,
        Target,
        drive_poses,
        make_frames,
        start,
        stop,
    )

    map_file, _, labels, (frame, half_width) = make_frames(work, 1, None)
    validator = Target("validator", "/bench/validator", VALIDATION)
    noop = Target("noop", "/bench/noop", NOOP_ANSWER)
    me = [str(Path(__file__).resolve()), "--as-node"]
    start(noop, [*me, str(work / "noop.json"), "noop", "--ros-args"], env, work / "noop.log")
    node_args = ["--ros-args", "-p", f"map_file:={map_file}", "-p", f"tile_radius_m:={DEFAULT_TILE_RADIUS_M}"]
    node_args += ["-p", f"coverage_radius_m:={COVERAGE_RADIUS_M}"]
    node_args += ["-p", f"tile_prefetch_m:={min(150.0, DEFAULT_TILE_RADIUS_M - VIEW_RADIUS_M - 1.0)}"]
    start(validator, [*me, str(work / "validator.json"), "validator", *node_args], env, work / "validator.log")
    bench = Bench([validator, noop], args.overlays, False)
    sent: dict[str, dict] = {"validator": {}, "noop": {}}
    arrived: dict[str, dict] = {"validator": {}, "noop": {}}
    try:
        bench.wait_for(noop)
        bench.wait_for(validator)
        image = bench.image_msgs(labels)[0]
        n = int(round(RATE_HZ * args.seconds / args.rounds))
        poses = drive_poses(frame, half_width, RATE_HZ, n * (args.rounds + 1))
        rounds = [[(image, pose) for pose in poses[k * n : (k + 1) * n]] for k in range(args.rounds + 1)]
        stamp = 1_700_000_000.0
        for k, frames in enumerate(rounds):  # the first round warms up: tiles, tables, allocator pools
            for target in (noop, validator):
                before = set(bench.sent)
                bench.run(target, RATE_HZ, len(frames) / RATE_HZ, frames, stamp)
                stamp += len(frames) / RATE_HZ + 20.0
                for key in set(bench.sent) - before if k > 0 else ():
                    name = f"{key[1]}.{key[2]:09d}"
                    sent[target.name][name] = bench.sent[key]
                    if key in bench.latency_ms:
                        arrived[target.name][name] = bench.sent[key] + 1e-3 * bench.latency_ms[key]
    finally:
        stop(validator)
        stop(noop)
        bench.close()
    return {"sent": sent, "arrived": arrived}


def main() -> int:
    if len(sys.argv) > 3 and sys.argv[1] == "--as-node":
        return as_node(Path(sys.argv[2]), sys.argv[3], sys.argv[4:])
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="seconds of frames per node at 30 Hz")
    parser.add_argument("--rounds", type=int, default=3, help="alternations between the no-op and the validator")
    parser.add_argument("--overlays", action="store_true", help="also subscribe to both overlays")
    parser.add_argument("--json", type=Path, help="write the figures here too")
    args = parser.parse_args()
    from transport_bench import bench_env

    from mapval_ros.node.transport import use_shipped_profile

    work = Path(tempfile.mkdtemp(prefix="node_path_"))
    env = bench_env()
    use_shipped_profile(env)
    os.environ.clear()
    os.environ.update(env)
    load = os.getloadavg()
    try:
        times = drive(args, work, env)
        frames = {name: json.loads((work / f"{name}.json").read_text()) for name in ("validator", "noop")}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"load {load[0]:.2f} → {os.getloadavg()[0]:.2f}, overlays subscribed: {args.overlays}")
    figures = {
        name: report(name, stages, frames[name], times["sent"][name], times["arrived"][name])
        for name, stages in (("validator", STAGES), ("noop", NOOP_STAGES))
    }
    if args.json:
        args.json.write_text(json.dumps({"load": load, **figures}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
