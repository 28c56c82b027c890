"""Geodetic conventions, said once: the local metric frame and headings.

REP-103: the local frame is ENU (x east, y north, metres); yaw is counter-clockwise
from east, in radians. GNSS headings (Cityscapes ``gpsHeading``) are compass
degrees, clockwise from north. Every conversion between these lives here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ArrayLike = float | np.ndarray


class LocalFrame:
    """A transverse Mercator projection centred on (lat0, lon0), scale 1, on WGS84.

    Near its centre this is conformal with negligible scale error (< 1e-6 within
    5 km) and its grid north equals true north at the centre, so ENU yaw measured
    in this frame equals yaw from true east to well under 0.1 degree across a tile.
    """

    def __init__(self, lat0: float, lon0: float) -> None:
        if not (math.isfinite(lat0) and math.isfinite(lon0)) or abs(lat0) > 85.0 or abs(lon0) > 180.0:
            raise ValueError(f"frame centre out of range: lat {lat0}, lon {lon0}")
        self.lat0 = float(lat0)
        self.lon0 = float(lon0)
        from pyproj import Transformer  # here, not at the top: the command line's parser imports this module

        # An explicit PROJ pipeline (degrees -> tmerc metres): the same numbers as
        # from_crs("EPSG:4326", tmerc) but built without a search of the CRS database,
        # which matters because every map tile makes a new frame.
        tmerc = f"+proj=tmerc +lat_0={self.lat0!r} +lon_0={self.lon0!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84"
        deg = "+proj=unitconvert +xy_in=deg +xy_out=rad"
        self._forward = Transformer.from_pipeline(f"+proj=pipeline +step {deg} +step {tmerc}")
        self._inverse = Transformer.from_pipeline(f"+proj=pipeline +step +inv {tmerc} +step +inv {deg}")

    def to_local(self, lat: ArrayLike, lon: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Latitude/longitude (degrees) to local (x east, y north) metres; vectorised."""
        x, y = self._forward.transform(np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64))
        return np.asarray(x), np.asarray(y)

    def point_to_local(self, lat: float, lon: float) -> tuple[float, float]:
        """One point to local (x, y) metres: :meth:`to_local`'s numbers, without its arrays (a sixth of the time)."""
        x, y = self._forward.transform(float(lon), float(lat))
        return float(x), float(y)

    def to_geodetic(self, x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Local metres to (lat, lon) degrees; vectorised."""
        lon, lat = self._inverse.transform(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        return np.asarray(lat), np.asarray(lon)

    def __repr__(self) -> str:
        return f"LocalFrame(lat0={self.lat0:.7f}, lon0={self.lon0:.7f})"


#: Metres in a degree of latitude, and of longitude at the equator, on a sphere: for a size or a margin, where
#: being off by up to 0.7 % (the ellipsoid's degrees of latitude) does not matter. Positions and distances go
#: through :class:`LocalFrame` or :func:`ground_distance_m`.
M_PER_DEGREE = 111_320.0

#: WGS84 semi-major axis (m) and first eccentricity squared.
_WGS84_A = 6_378_137.0
_WGS84_E2 = 6.69437999014e-3
#: The smallest meridional radius of curvature (m), at the equator: a(1 - e²).
_MIN_MERIDIAN_RADIUS = _WGS84_A * (1.0 - _WGS84_E2)

#: A lon/lat box: (min_lon, min_lat, max_lon, max_lat), degrees.
Box = tuple[float, float, float, float]


def grow_box(box: Box, margin_m: float) -> Box:
    """``box`` grown by ``margin_m`` on every side: it holds every point within ``margin_m`` of the box.

    Uses the ellipsoid's smallest radii of curvature, a degree of longitude where it is
    shortest (the latitude furthest from the equator) and 1 % slack, so the box is
    always a little too large, never too small: for selecting candidates and refusing
    positions far out, where the exact test happens in metres.
    """
    min_lon, min_lat, max_lon, max_lat = box
    reach = margin_m * 1.01 + 1.0
    dlat = math.degrees(reach / _MIN_MERIDIAN_RADIUS)
    far_lat = min(max(abs(min_lat), abs(max_lat)) + dlat, 89.9)
    dlon = math.degrees(reach / (_WGS84_A * math.cos(math.radians(far_lat))))
    return (min_lon - dlon, min_lat - dlat, max_lon + dlon, max_lat + dlat)


def box_size_m(box: Box) -> tuple[float, float]:
    """A box's width (east-west, at its centre's latitude) and height in metres (a size: :data:`M_PER_DEGREE`)."""
    min_lon, min_lat, max_lon, max_lat = box
    coslat = math.cos(math.radians(0.5 * (min_lat + max_lat)))
    return (max_lon - min_lon) * M_PER_DEGREE * coslat, (max_lat - min_lat) * M_PER_DEGREE


def box_circle(box: Box) -> tuple[float, float, float]:
    """The centre (lat, lon) of a box and the radius (m) of the circle about it through its corners."""
    min_lon, min_lat, max_lon, max_lat = box
    return 0.5 * (min_lat + max_lat), 0.5 * (min_lon + max_lon), 0.5 * math.hypot(*box_size_m(box))


def ground_distance_m(lat0: float, lon0: float, lat1: float, lon1: float) -> float:
    """Distance (m) between two nearby WGS84 positions (degrees), without a projection.

    The meridional and prime-vertical radii of curvature at the mean latitude scale the
    differences: within a few kilometres this agrees with :class:`LocalFrame` distances to
    1e-7 (relative) at a small part of the cost of making a frame (docs/benchmarks.md, *Small calls*):
    for the coverage and motion checks done on every fix and frame.
    """
    mean = math.radians(0.5 * (lat0 + lat1))
    w = 1.0 - _WGS84_E2 * math.sin(mean) ** 2
    north = math.radians(lat1 - lat0) * _WGS84_A * (1.0 - _WGS84_E2) / w**1.5
    east = math.radians(lon1 - lon0) * _WGS84_A / math.sqrt(w) * math.cos(mean)
    return math.hypot(east, north)


def compass_to_yaw(heading_deg: ArrayLike) -> ArrayLike:
    """Compass heading (degrees clockwise from north) to ENU yaw (radians, CCW from east) in (-pi, pi]."""
    yaw = np.deg2rad(90.0 - np.asarray(heading_deg, dtype=np.float64))
    wrapped = np.pi - np.mod(np.pi - yaw, 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def yaw_to_compass(yaw_rad: ArrayLike) -> ArrayLike:
    """ENU yaw (radians, CCW from east) to compass heading (degrees clockwise from north) in [0, 360)."""
    heading = np.mod(90.0 - np.rad2deg(np.asarray(yaw_rad, dtype=np.float64)), 360.0)
    return float(heading) if np.ndim(heading) == 0 else heading


def yaw_to_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """A rotation about +z (ENU up) as a unit quaternion (x, y, z, w), as geometry_msgs orders it."""
    half = 0.5 * float(yaw_rad)
    return (0.0, 0.0, math.sin(half), math.cos(half))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about +z) of a quaternion; raises ValueError for a zero or non-finite one.

    The quaternion is normalised first, so a slightly unnormalised input still gives its yaw.
    """
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion ({x}, {y}, {z}, {w}) has no orientation")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@dataclass(frozen=True)
class GeoPose:
    """A vehicle pose on the map: WGS84 latitude/longitude (degrees) and ENU yaw (radians, CCW from east)."""

    lat: float
    lon: float
    yaw: float

    @classmethod
    def from_compass(cls, lat: float, lon: float, heading_deg: float) -> GeoPose:
        """From a GNSS fix and a compass heading (degrees clockwise from north), e.g. Cityscapes vehicle JSON."""
        return cls(float(lat), float(lon), float(compass_to_yaw(heading_deg)))

    @property
    def heading_deg(self) -> float:
        """The compass heading of this pose (degrees clockwise from north, [0, 360))."""
        return float(yaw_to_compass(self.yaw))
