"""What the study tests share besides their fixtures (study/conftest.py makes the datasets): a generated
dataset and the study command on it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: The real OSM extract the study datasets are generated on, their image size and error schedule.
EXTRACT = "darmstadt-komponistenviertel.osm.pbf"
SIZE = (256, 128)
SCHEDULE = "fp:12x4,none,fn:12x4,none"
#: Frames whose ground truth gets a patch of the label ground in the clean dataset.
GROUND_FRAMES = (1, 5)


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
