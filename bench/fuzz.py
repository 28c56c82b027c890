"""Seeded mutants of real inputs through the ``mapval`` CLI: exit codes, tracebacks, hangs.

    python bench/fuzz.py [--mutants 200] [--formats osm,pbf,...] [--seed 0] [--timeout 60] [--jobs 2] [--keep DIR]

For each format, ``--mutants`` mutants of a real seed file (``test/_mutants.py``:
byte flips, truncations, repeated and moved blocks, edited attributes, impossible
JSON values, label PNGs re-encoded or resized, PBF blocks repeated, dropped or
moved) each run in a fresh
``python -m mapval_ros`` process, with a timeout. Printed per format: the
exit-code histogram, tracebacks, hangs, runs with more than two stderr lines, and
mutants certain to be corrupt that still gave numbers (exit 0). Mutant ``i`` of a
format is the same on every run (its random generator is seeded by
``seed:format:i``); ``--keep`` saves every failing mutant and its stderr there.

Seed files: the real extract ``darmstadt-komponistenviertel.osm.pbf`` of
``../shared/data/osm`` (as PBF, OSM XML and gzip XML), one generated
Cityscapes frame (``mapval synth``, 512×256) for the camera JSON, vehicle JSON
and label PNG, and a bag converted from two generated frames (1024×512, its
images chunks of their own) for its ``.mcap`` and ``metadata.yaml``, read by
``mapval replay`` (publishing with no subscriber, on localhost: run it with
your own ``ROS_DOMAIN_ID``). A format is one entry of :data:`FORMATS`: how to make its seed,
how to mutate it, and which command reads the mutant.
"""

from __future__ import annotations

import argparse
import functools
import gzip
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

import osmium  # noqa: E402

from _mutants import (  # noqa: E402
    mutate_gzip_xml,
    mutate_json,
    mutate_label_png,
    mutate_mcap,
    mutate_metadata_yaml,
    mutate_osm_xml,
    mutate_pbf,
)
from mapval_ros.bag.convert import convert  # noqa: E402
from mapval_ros.bag.options import ConvertOptions  # noqa: E402
from mapval_ros.dataset import CityscapesDataset  # noqa: E402
from mapval_ros.synth.generate import synthesize  # noqa: E402
from mapval_ros.synth.truth import PREDICTIONS_DIR  # noqa: E402

EXTRACT = ROOT.parent / "shared" / "data" / "osm" / "darmstadt-komponistenviertel.osm.pbf"
Mutator = Callable[[bytes, random.Random], "tuple[bytes, bool]"]


@dataclass
class Seed:
    """A seed file and how a mutant of it is put in place and read: ``place(bytes, scratch) -> argv``."""

    data: bytes
    place: Callable[[bytes, Path], list[str]]
    env: dict[str, str] = field(default_factory=dict)  # set for the command, over this process's environment


@dataclass
class Format:
    name: str
    make_seed: Callable[[Path], Seed]  # called once, in a work folder of its own
    mutate: Mutator


def _map_seed(suffix: str, source: Callable[[Path], bytes]) -> Callable[[Path], Seed]:
    """A map format: the mutant is written as ``mutant<suffix>`` and read by ``mapval map info``."""

    def make(work: Path) -> Seed:
        def place(mutant: bytes, scratch: Path) -> list[str]:
            path = scratch / f"mutant{suffix}"
            path.write_bytes(mutant)
            return ["map", "info", str(path)]

        return Seed(source(work), place)

    return make


def _extract_xml(work: Path) -> bytes:
    path = work / "extract.osm"
    with osmium.SimpleWriter(str(path)) as writer:
        for obj in osmium.FileProcessor(str(EXTRACT)):
            writer.add(obj)
    return path.read_bytes()


def _frame_seed(which: str) -> Callable[[Path], Seed]:
    """A per-frame file of a one-frame generated dataset: the mutant replaces it, ``mapval validate`` reads it."""

    def make(work: Path) -> Seed:
        root = work / "dataset"
        synthesize(root, frames=1, seed=11, size=(512, 256))
        (frame,) = CityscapesDataset(root).frames("val")
        relative = getattr(frame, which).relative_to(root)

        def place(mutant: bytes, scratch: Path) -> list[str]:
            copy = scratch / "dataset"
            shutil.copytree(root, copy, copy_function=os.link)  # hard links: only the mutated file is new
            target = copy / relative
            target.unlink()
            target.write_bytes(mutant)
            return [
                "validate",
                "--dataset",
                str(copy),
                "--split",
                "val",
                "--map",
                str(copy / "town.osm"),
                "--out",
                str(scratch / "metrics.csv"),
            ]

        return Seed((root / relative).read_bytes(), place)

    return make


def _bag_seed(which: str) -> Callable[[Path], Seed]:
    """A file of a converted bag; the mutant replaces it and ``mapval replay`` plays the bag (fast, on localhost)."""

    def make(work: Path) -> Seed:
        dataset = work / "dataset"
        synthesize(dataset, frames=2, seed=11, size=(1024, 512))
        [summary] = convert(
            dataset, ConvertOptions(out=work / "bags", predictions=dataset / PREDICTIONS_DIR), progress=False
        )
        bag = summary.path
        name = f"{bag.name}.mcap" if which == "mcap" else which

        def place(mutant: bytes, scratch: Path) -> list[str]:
            copy = scratch / bag.name
            shutil.copytree(bag, copy, copy_function=os.link)
            (copy / name).unlink()
            (copy / name).write_bytes(mutant)
            return ["replay", str(copy), "--rate", "1000"]

        return Seed((bag / name).read_bytes(), place, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})

    return make


#: The formats, by name: add an entry to fuzz another reader.
FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format("osm", _map_seed(".osm", _extract_xml), mutate_osm_xml),
        Format("pbf", _map_seed(".osm.pbf", lambda work: EXTRACT.read_bytes()), mutate_pbf),
        Format(
            "osm.gz", _map_seed(".osm.gz", lambda work: gzip.compress(_extract_xml(work), mtime=0)), mutate_gzip_xml
        ),
        Format("camera", _frame_seed("camera"), lambda data, rng: mutate_json(data, rng, optional=("baseline",))),
        Format("vehicle", _frame_seed("vehicle"), mutate_json),
        Format("label_png", _frame_seed("label_ids"), mutate_label_png),
        Format("mcap", _bag_seed("mcap"), mutate_mcap),
        Format("metadata.yaml", _bag_seed("metadata.yaml"), mutate_metadata_yaml),
    )
}


@dataclass
class Outcome:
    index: int
    code: int | None  # None: killed at the timeout
    stderr: str
    corrupt: bool
    seconds: float
    mutant: bytes = field(repr=False, default=b"")

    @property
    def traceback(self) -> bool:
        return "Traceback (most recent call last)" in self.stderr

    @property
    def too_many_lines(self) -> bool:
        return len(self.stderr.strip().splitlines()) > 2

    @property
    def corrupt_accepted(self) -> bool:
        return self.corrupt and self.code == 0

    @property
    def failed(self) -> bool:
        return (
            self.code is None
            or self.code not in (0, 2)
            or self.traceback
            or self.too_many_lines
            or self.corrupt_accepted
        )


def run_mutant(fmt: Format, seed: Seed, base_seed: int, index: int, timeout: float) -> Outcome:
    rng = random.Random(f"{base_seed}:{fmt.name}:{index}")
    mutant, corrupt = fmt.mutate(seed.data, rng)
    with tempfile.TemporaryDirectory(prefix="mapval-fuzz-") as scratch:
        argv = seed.place(mutant, Path(scratch))
        start = time.monotonic()
        try:
            result = subprocess.run(
                [sys.executable, "-m", "mapval_ros", *argv],
                capture_output=True,
                text=True,
                errors="replace",
                timeout=timeout,
                cwd=scratch,
                env={**os.environ, **seed.env},
            )
            code, stderr = result.returncode, result.stderr
        except subprocess.TimeoutExpired as exc:
            code = None
            stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
    return Outcome(index, code, stderr, corrupt, time.monotonic() - start, mutant)


def _keep(keep: Path, fmt: Format, outcome: Outcome) -> None:
    folder = keep / fmt.name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{outcome.index:05d}.mutant").write_bytes(outcome.mutant)
    (folder / f"{outcome.index:05d}.stderr").write_text(f"exit {outcome.code}\n{outcome.stderr}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mutants", type=int, default=200, help="mutants per format (default 200)")
    parser.add_argument("--formats", default=",".join(FORMATS), help=f"comma list of {', '.join(FORMATS)}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds before a run counts as a hang")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    parser.add_argument("--keep", type=Path, default=None, help="save failing mutants and their stderr here")
    args = parser.parse_args()
    names = [n.strip() for n in args.formats.split(",") if n.strip()]
    unknown = [n for n in names if n not in FORMATS]
    if unknown:
        parser.error(f"unknown format(s) {', '.join(unknown)}; known: {', '.join(FORMATS)}")
    if not EXTRACT.is_file():
        parser.error(f"the seed extract {EXTRACT} is missing")
    print(
        f"load average {os.getloadavg()[0]:.2f}; {args.mutants} mutants per format, seed {args.seed}, "
        f"timeout {args.timeout:g} s, {args.jobs} jobs"
    )
    print(
        f"{'format':<10} {'runs':>5} {'exit codes':<28} {'tracebacks':>10} {'hangs':>6} {'>2 lines':>8} "
        f"{'corrupt→0':>9} {'s/run':>6}"
    )
    totals = Counter()
    with tempfile.TemporaryDirectory(prefix="mapval-fuzz-seeds-") as work:
        for name in names:
            fmt = FORMATS[name]
            folder = Path(work) / name.replace(".", "_")
            folder.mkdir()
            seed = fmt.make_seed(folder)
            with ThreadPoolExecutor(args.jobs) as pool:
                outcomes = list(
                    pool.map(
                        functools.partial(run_mutant, fmt, seed, args.seed, timeout=args.timeout), range(args.mutants)
                    )
                )
            codes = Counter("hang" if o.code is None else o.code for o in outcomes)
            row = Counter(
                tracebacks=sum(o.traceback for o in outcomes),
                hangs=codes.get("hang", 0),
                other=sum(o.code is not None and o.code not in (0, 2) for o in outcomes),
                lines=sum(o.too_many_lines for o in outcomes),
                corrupt=sum(o.corrupt_accepted for o in outcomes),
                runs=len(outcomes),
            )
            totals.update(row)
            histogram = " ".join(f"{k}:{v}" for k, v in sorted(codes.items(), key=lambda kv: str(kv[0])))
            mean = sum(o.seconds for o in outcomes) / max(1, len(outcomes))
            print(
                f"{name:<10} {row['runs']:>5} {histogram:<28} {row['tracebacks']:>10} {row['hangs']:>6} "
                f"{row['lines']:>8} {row['corrupt']:>9} {mean:>6.2f}",
                flush=True,
            )
            for outcome in outcomes:
                if outcome.failed:
                    last = outcome.stderr.strip().splitlines()[-1:] or [""]
                    print(f"    {name} mutant {outcome.index}: exit {outcome.code}: {last[0][:160]}")
                    if args.keep is not None:
                        _keep(args.keep, fmt, outcome)
    print(
        f"{'total':<10} {totals['runs']:>5} {'':<28} {totals['tracebacks']:>10} {totals['hangs']:>6} "
        f"{totals['lines']:>8} {totals['corrupt']:>9}"
    )
    return 0 if not any(totals[k] for k in ("tracebacks", "hangs", "other", "lines", "corrupt")) else 1


if __name__ == "__main__":
    sys.exit(main())
