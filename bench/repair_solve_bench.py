"""CPU of one solve of the map repair's joint fit (``repair_solve._solve``) as the frames grow.

Random profiles (four ways a frame, of ``ways`` mapped ways, lines at any angle), the same for every version:
run it from two checkouts to compare them. The paper's study has 3475 frames.

    python bench/repair_solve_bench.py [--sizes 200x60 400x100 800x200 3475x1000 3475x3000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mapval_ros.study.repair_fit import Intervals, Profiles
from mapval_ros.study.repair_solve import _solve

PER_FRAME = 4


def profiles(frames: int, ways: int, seed: int = 1) -> tuple[Profiles, np.ndarray]:
    rng = np.random.default_rng(seed)
    frame = np.repeat(np.arange(frames), PER_FRAME)
    angle = rng.uniform(0.0, np.pi, len(frame))
    low = rng.normal(-3.0, 0.3, len(frame))
    high = low + 6.0 + rng.normal(0.0, 0.3, len(frame))
    intervals = Intervals(low, high, np.full(len(frame), 50), np.ones(len(frame), dtype=bool))
    made = Profiles(frame, rng.integers(0, ways, len(frame)), np.stack([np.cos(angle), np.sin(angle)], 1), intervals)
    return made, rng.normal(0.0, 3.0, (frames, 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["200x60", "400x100", "800x200", "3475x1000", "3475x3000"])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for size in args.sizes:
        frames, ways = (int(v) for v in size.split("x"))
        made, gps = profiles(frames, ways)
        spent = []
        for _ in range(args.repeat):
            start = time.process_time()
            _solve(made, ways, gps, 3.0, np.zeros(frames, dtype=bool))
            spent.append(time.process_time() - start)
        best = min(spent)
        print(f"{frames:5d} frames, {ways:4d} ways: {best:8.3f} s CPU a solve (best of {args.repeat})", flush=True)


if __name__ == "__main__":
    main()
