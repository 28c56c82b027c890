"""What the study tests share besides their fixtures (study/conftest.py makes the datasets): a generated
dataset and the study command on it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.map_error import MapDistortion
from mapval_ros.synth.truth import read_truth

#: The real OSM extract the study datasets are generated on, their image size and error schedule.
EXTRACT = "darmstadt-komponistenviertel.osm.pbf"
SIZE = (256, 128)
SCHEDULE = "fp:12x4,none,fn:12x4,none"
#: Frames whose ground truth gets a patch of the label ground in the clean dataset.
GROUND_FRAMES = (1, 5)
#: How the erroneous world differs from its map, as real OSM does: per-road shifts σ 0.8 m, widths ×0.75–1.3,
#: a third of the service roads unmapped.
MAP_ERROR = MapDistortion(0.8, (0.75, 1.3), 1 / 3)


@dataclass(frozen=True)
class Generated:
    root: Path
    map_file: Path
    truth: dict[str, dict]

    @property
    def predictions(self) -> Path:
        return self.root / "predictions"

    def study_args(self, out: Path, *extra: str) -> list[str]:
        return [
            "study",
            "--dataset",
            str(self.root),
            "--split",
            "val",
            "--map",
            str(self.map_file),
            "--predictions",
            str(self.predictions),
            "--out",
            str(out),
            "--workers",
            "1",
            *extra,
        ]

    def injected(self, kind: str) -> set[str]:
        """Frames whose prediction carries an injected error of ``kind`` (fp or fn)."""
        return {name for name, t in self.truth.items() if any(e["kind"] == kind for e in t["errors"])}


def erroneous_drive(root: Path, osm_dir: Path, frames: int, seed: int, world_seed: int | None = None) -> Generated:
    """A drive (GPS noise 5 m / 4°) over a world that differs from its map by :data:`MAP_ERROR`, with the map to
    validate against (the extract less the unmapped roads). One ``world_seed`` and two seeds are two drives
    over one world."""
    synthesize(
        root,
        osm_dir / EXTRACT,
        frames=frames,
        seed=seed,
        world_seed=world_seed,
        gps_noise_m=5.0,
        heading_noise_deg=4.0,
        size=SIZE,
        errors=SCHEDULE,
        map_error=MAP_ERROR,
    )
    truth = read_truth(root)
    return Generated(root, Path(next(iter(truth.values()))["map"]), truth)
