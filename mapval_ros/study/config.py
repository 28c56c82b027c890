"""What a study run is given: everything a worker needs to compute a frame, and what makes two runs the same."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from ..localize.search import DEFAULT_RADIUS_M
from ..map.coverage import COVERAGE_RADIUS_M
from ..validation.bev import BevGrid


@dataclass(frozen=True)
class StudyConfig:
    """The inputs and options of a study; picklable, so workers (processes, Dask) rebuild their context from it.

    ``poses`` is a ``poses.csv`` to take instead of correcting; ``pose_sigma`` (m), when
    given, says those poses are precise to it (RTK, a localization stack): the map
    repair anchors each frame at its pose with that σ instead of at its GPS fix
    (:mod:`.repair_solve`). No frame's record depends on it, so it is not in :meth:`key`.
    ``coverage_radius`` (m) is the node's ``coverage_radius_m``: a frame with no map road within it of its pose
    (before correction) is measured but not judged (:mod:`~mapval_ros.map.coverage`).
    ``maps`` are tried in order and a frame uses the first that covers it. Paths must
    be readable where the workers run (on a cluster: a shared file system).
    """

    dataset: Path
    predictions: Path
    maps: tuple[Path, ...]
    map_format: str = "auto"
    label_encoding: str = "labelIds"
    poses: Path | None = None
    method: str = "dense"
    search_radius: float = DEFAULT_RADIUS_M
    roi: Path | None = None
    grid: BevGrid = BevGrid()
    occluders: str = "ground"
    edge_tolerance: float = 0.0
    coverage_radius: float = COVERAGE_RADIUS_M
    pose_sigma: float | None = None

    def key(self) -> dict[str, object]:
        """What a frame's result depends on, as JSON values: a resumed run must have the same."""
        g = self.grid
        return {
            "dataset": str(self.dataset.resolve()),
            "predictions": str(self.predictions.resolve()),
            "maps": [_content(p) for p in self.maps],
            "map_format": self.map_format,
            "label_encoding": self.label_encoding,
            "poses": str(self.poses.resolve()) if self.poses is not None else None,
            "method": self.method if self.poses is None else None,
            "search_radius": self.search_radius if self.poses is None else None,
            "roi": _content(self.roi) if self.roi is not None else None,
            "bev": [g.x_min, g.x_max, g.half_width, g.cell],
            "occluders": self.occluders,
            "edge_tolerance": self.edge_tolerance,
            "coverage_radius": self.coverage_radius,
        }


def _content(path: Path) -> str:
    """What a frame's result depends on of a file: its bytes (a study's learned roi.png is in its own folder,
    which a copied study is not; the repair writes a fold's map again at the same path), or its path when it cannot
    be read (the study says why)."""
    digest = hashlib.sha1()
    try:
        with path.open("rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):  # in chunks: a map can be a country's
                digest.update(chunk)
    except OSError:
        return str(path.resolve())
    return "sha1:" + digest.hexdigest()
