"""A world that differs from its street map the way the real one does, for generated frames.

Real OpenStreetMap roads sit up to a metre off, their widths are guesses and
service roads are often missing. Frames ray-cast over the very map they are
validated against score dice ≈ 1 at the true pose, so thresholds learnt on them
would say nothing about a real city. :class:`MapDistortion` perturbs the map's road
arrays into the *world* the frames are drawn from, seeded:

- each way's centreline moves sideways by N(0, ``shift_sigma_m``²) metres (every
  vertex along its own normal, so a curve stays a curve);
- each way's width is multiplied by a factor drawn uniformly from ``width_factor``;
- a share ``unmapped_service`` of the ``service`` ways exists in the world but not
  in the map: :func:`write_map_without` writes the map file without them, the
  map the study must be given.

Area polygons (``area:highway``) and HD-map lane surfaces keep their geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import osmium

from ..errors import ConfigError
from ..geo import LocalFrame
from ..map.roads import RoadArrays

SERVICE = "service"


@dataclass(frozen=True)
class MapDistortion:
    """How the world differs from the map: lateral shift σ (m), width factor range, share of service ways unmapped."""

    shift_sigma_m: float = 0.0
    width_factor: tuple[float, float] = (1.0, 1.0)
    unmapped_service: float = 0.0

    def __post_init__(self) -> None:
        lo, hi = self.width_factor
        if not (np.isfinite(self.shift_sigma_m) and 0.0 <= self.shift_sigma_m <= 5.0):
            raise ConfigError(f"map shift σ must be in [0, 5] m, got {self.shift_sigma_m}")
        if not (0.2 <= lo <= hi <= 3.0):
            raise ConfigError(f"width factors must satisfy 0.2 <= low <= high <= 3, got {lo}, {hi}")
        if not 0.0 <= self.unmapped_service <= 1.0:
            raise ConfigError(f"the unmapped share of service roads must be in [0, 1], got {self.unmapped_service}")

    @property
    def any(self) -> bool:
        return self.shift_sigma_m > 0 or self.width_factor != (1.0, 1.0) or self.unmapped_service > 0

    def perturb(self, roads: RoadArrays, frame: LocalFrame, rng: np.random.Generator) -> tuple[RoadArrays, np.ndarray]:
        """The world's road arrays, and the ids of the service ways the map will not have (sorted).

        Draws per way, in the order of the sorted way ids, so a run is reproducible from its seed.
        """
        ways, way_of_piece = np.unique(roads.way_id, return_inverse=True)
        shift = rng.normal(0.0, self.shift_sigma_m, len(ways)) if self.shift_sigma_m > 0 else np.zeros(len(ways))
        factor = rng.uniform(*self.width_factor, len(ways))
        unmapped_draw = rng.random(len(ways))
        service = np.zeros(len(ways), dtype=bool)
        if SERVICE in roads.classes:
            is_service = roads.highway == roads.classes.index(SERVICE)
            service[way_of_piece[is_service]] = True
        unmapped = ways[service & (unmapped_draw < self.unmapped_service)]
        lonlat = _shift_sideways(roads, frame, shift[way_of_piece])
        return replace(roads, lonlat=lonlat, width=roads.width * factor[way_of_piece]), unmapped


def _shift_sideways(roads: RoadArrays, frame: LocalFrame, shift_per_piece: np.ndarray) -> np.ndarray:
    """Vertices moved by each piece's shift along the vertex normal (left of the direction of travel positive)."""
    if len(roads) == 0 or not np.any(shift_per_piece):
        return roads.lonlat.copy()
    x, y = frame.to_local(roads.lonlat[:, 1], roads.lonlat[:, 0])
    xy = np.column_stack([x, y])
    piece = np.repeat(np.arange(len(roads)), roads.lengths)
    step = np.diff(xy, axis=0)
    same = piece[1:] == piece[:-1]
    norm = np.hypot(step[:, 0], step[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where((same & (norm > 0))[:, None], step / norm[:, None], 0.0)
    left = np.column_stack([-unit[:, 1], unit[:, 0]])
    normal = np.zeros_like(xy)
    normal[1:] += left  # the segment arriving at each vertex
    normal[:-1] += left  # the segment leaving it
    length = np.hypot(normal[:, 0], normal[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        normal = np.where(length[:, None] > 1e-9, normal / length[:, None], 0.0)
    moved = xy + normal * shift_per_piece[piece][:, None]
    lat, lon = frame.to_geodetic(moved[:, 0], moved[:, 1])
    return np.column_stack([lon, lat])


def write_map_without(source: Path, out: Path, way_ids: np.ndarray) -> Path:
    """Copy the OSM file ``source`` to ``out`` (format from its name) without the ways ``way_ids``."""
    drop = {int(w) for w in way_ids}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.unlink(missing_ok=True)
    with osmium.SimpleWriter(str(out)) as writer:
        for obj in osmium.FileProcessor(str(source)):
            if isinstance(obj, osmium.osm.Way) and obj.id in drop:
                continue
            writer.add(obj)
    return out
