"""The Cityscapes pinhole camera: calibration JSON, projection, ground rays, horizon.

Conventions (cityscapesScripts ``box3dImageTransform.py``; paper Sec. II-A, step C3), said once here:
the vehicle frame is ISO 8855 (origin on the ground below the rear axle, x forward,
y left, z up); the camera frame has the same axis order; camera-to-vehicle rotation
R = Rz(yaw)·Ry(pitch)·Rx(roll), camera position t = (x, y, z). A vehicle point p
projects as c = Rᵀ(p − t), u = u0 − fx·c_y/c_x, v = v0 − fy·c_z/c_x. Pixel (i, j)
has its centre at u = i, v = j (OpenCV's convention), so the image spans
[−0.5, W − 0.5) × [−0.5, H − 0.5).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError

DEFAULT_IMAGE_SIZE = (2048, 1024)
#: A real Cityscapes calibration (``camera/aachen_000001_000019_camera.json``), the example camera everywhere
#: one is needed without a dataset: the generated scenes, the shipped node parameters, tests and benches.
EXAMPLE_CALIBRATION: dict[str, dict[str, float]] = {
    "extrinsic": {"baseline": 0.209313, "pitch": 0.038, "roll": 0.0, "x": 1.7, "y": 0.1, "yaw": -0.0195, "z": 1.22},
    "intrinsic": {"fx": 2262.52, "fy": 2265.3017905988554, "u0": 1096.98, "v0": 513.137},
}
_EXTRINSIC = ("pitch", "roll", "yaw", "x", "y", "z")
_INTRINSIC = ("fx", "fy", "u0", "v0")
#: Where a camera on a vehicle can be (vehicle frame, metres and radians); the node's camera.* parameter ranges
#: are these (runtime/settings.py). At least 5 cm above the ground: lower is no camera on a vehicle.
MOUNT_LIMITS = {
    "x": (-10.0, 10.0),
    "y": (-5.0, 5.0),
    "z": (0.05, 10.0),
    "roll": (-math.pi, math.pi),
    "pitch": (-math.pi / 2, math.pi / 2),
    "yaw": (-math.pi, math.pi),
}
#: Field of view (degrees, each axis) a rectified pinhole camera can have: beyond it the focal
#: lengths belong to another image size or are corrupt (fx 1e308 sees 0°, and every pixel one spot).
FOV_LIMITS_DEG = (5.0, 170.0)


def _is_number(value: object) -> bool:
    """A number (numpy's included), not text or a bool: a calibration file holds numbers."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll): camera axes expressed in the vehicle frame."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    rotation: NDArray[np.float64] = rz @ ry @ rx
    return rotation


@dataclass(frozen=True)
class CameraModel:
    """A rectified Cityscapes camera for images of ``width`` × ``height`` pixels.

    Construct with :meth:`from_json`; the constructor checks that the numbers can
    describe a real forward camera above the ground and raises
    :class:`~mapval_ros.errors.CalibrationError` otherwise.
    """

    fx: float
    fy: float
    u0: float
    v0: float
    x: float
    y: float
    z: float
    yaw: float
    pitch: float
    roll: float
    width: int = DEFAULT_IMAGE_SIZE[0]
    height: int = DEFAULT_IMAGE_SIZE[1]
    baseline: float | None = None

    def __post_init__(self) -> None:
        numbers = {name: getattr(self, name) for name in _INTRINSIC + _EXTRINSIC}
        if self.baseline is not None:
            numbers["baseline"] = self.baseline
        bad = [name for name, value in numbers.items() if not math.isfinite(value)]
        if bad:
            raise CalibrationError(f"camera calibration has non-finite {', '.join(bad)}")
        if self.width <= 0 or self.height <= 0:
            raise CalibrationError(f"image size must be positive, got {self.width}×{self.height}")
        if self.fx <= 0 or self.fy <= 0:
            raise CalibrationError(f"focal lengths must be positive, got fx {self.fx}, fy {self.fy}")
        if self.z <= 0:
            raise CalibrationError(f"camera height z = {self.z} m: the camera must be above the ground")
        outside = [
            f"{name} {getattr(self, name):g}"
            for name, (lo, hi) in MOUNT_LIMITS.items()
            if not lo <= getattr(self, name) <= hi
        ]
        if outside:
            raise CalibrationError(
                f"camera mounting outside what a vehicle carries ({', '.join(outside)}; limits "
                + ", ".join(f"{n} {lo:g}..{hi:g}" for n, (lo, hi) in MOUNT_LIMITS.items())
                + ")"
            )
        if self.baseline is not None and not 0.0 < self.baseline <= MOUNT_LIMITS["x"][1]:
            raise CalibrationError(
                f"stereo baseline {self.baseline:g} m is not a camera pair on a vehicle "
                f"(0 < baseline ≤ {MOUNT_LIMITS['x'][1]:g} m)"
            )
        fov = self.field_of_view_deg
        lo, hi = FOV_LIMITS_DEG
        if not all(lo <= f <= hi for f in fov):
            raise CalibrationError(
                f"field of view {fov[0]:.3g}° × {fov[1]:.3g}° (fx {self.fx:g}, fy {self.fy:g} on "
                f"{self.width}×{self.height}) is outside {lo:g}–{hi:g}°: intrinsics of another image "
                "size, or corrupt"
            )
        # The principal point of a rectified camera lies near the image centre; half an
        # image outside means the intrinsics belong to another image size.
        if not (
            -0.5 * self.width <= self.u0 <= 1.5 * self.width and -0.5 * self.height <= self.v0 <= 1.5 * self.height
        ):
            raise CalibrationError(
                f"principal point ({self.u0}, {self.v0}) is far outside the {self.width}×{self.height} image "
                "(intrinsics for another image size?)"
            )
        bottom = np.array([-0.5, 0.5 * (self.width - 1), self.width - 0.5])
        _, _, valid = self.ground_points(bottom, np.full(3, self.height - 0.5))
        if not valid.any():
            raise CalibrationError(
                f"the camera sees no ground (pitch {self.pitch:.3f} rad, roll {self.roll:.3f} rad): "
                "it looks away from the ground plane"
            )

    @classmethod
    def from_json(
        cls, source: str | Path | dict[str, Any], image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE
    ) -> CameraModel:
        """From a Cityscapes ``*_camera.json`` (path or parsed dict) for images of ``image_size`` (w, h)."""
        if isinstance(source, dict):
            data, where = source, "camera calibration"
        else:
            where = str(source)
            try:
                data = json.loads(Path(source).read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise CalibrationError(f"cannot read camera calibration {where}: {exc}") from exc
        try:
            extrinsic, intrinsic = data["extrinsic"], data["intrinsic"]
            raw = {name: extrinsic[name] for name in _EXTRINSIC}
            raw.update({name: intrinsic[name] for name in _INTRINSIC})
            baseline = extrinsic.get("baseline")
        except KeyError as exc:
            raise CalibrationError(f"{where}: missing calibration field {exc}") from None
        except (TypeError, AttributeError):
            raise CalibrationError(
                f"{where}: expected the objects extrinsic and intrinsic of a Cityscapes camera JSON"
            ) from None
        if baseline is not None:
            raw["baseline"] = baseline
        text = [f"{name} {value!r}" for name, value in raw.items() if not _is_number(value)]
        if text:
            raise CalibrationError(f"{where}: calibration value is not a number ({', '.join(text)})")
        values = {name: float(value) for name, value in raw.items() if name != "baseline"}
        width, height = (int(s) for s in image_size)
        return cls(width=width, height=height, baseline=None if baseline is None else float(baseline), **values)

    def to_json_dict(self) -> dict[str, dict[str, float]]:
        """The Cityscapes camera JSON layout (for the calibration's own image size)."""
        extrinsic = {name: getattr(self, name) for name in _EXTRINSIC}
        if self.baseline is not None:
            extrinsic["baseline"] = self.baseline
        return {
            "extrinsic": dict(sorted(extrinsic.items())),
            "intrinsic": {name: getattr(self, name) for name in _INTRINSIC},
        }

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.width, self.height)

    @property
    def field_of_view_deg(self) -> tuple[float, float]:
        """Horizontal and vertical angle the image spans, degrees (the principal point need not be central)."""

        def span(f: float, c: float, size: int) -> float:
            return math.degrees(math.atan((c + 0.5) / f) + math.atan((size - 0.5 - c) / f))

        return span(self.fx, self.u0, self.width), span(self.fy, self.v0, self.height)

    @property
    def rotation(self) -> np.ndarray:
        return rotation(self.yaw, self.pitch, self.roll)

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera for an image resized to ``width`` × ``height`` (e.g. a 1024×512 mask).

        With pixel centres at integer coordinates a resize maps u to (u + 0.5)·s − 0.5.
        """
        sx, sy = width / self.width, height / self.height
        return CameraModel(
            fx=self.fx * sx,
            fy=self.fy * sy,
            u0=(self.u0 + 0.5) * sx - 0.5,
            v0=(self.v0 + 0.5) * sy - 0.5,
            x=self.x,
            y=self.y,
            z=self.z,
            yaw=self.yaw,
            pitch=self.pitch,
            roll=self.roll,
            width=int(width),
            height=int(height),
            baseline=self.baseline,
        )

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vehicle-frame points (N, 3) → pixel (u, v) and ``valid`` (in front and inside the image)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        c = (p - self.position) @ self.rotation  # rows are Rᵀ(p − t)
        cx = c[:, 0]
        in_front = cx > 1e-6
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(in_front, 1.0 / np.where(in_front, cx, 1.0), np.nan)
        u = self.u0 - self.fx * c[:, 1] * inv
        v = self.v0 - self.fy * c[:, 2] * inv
        with np.errstate(invalid="ignore"):
            valid = in_front & (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)
        return u, v, valid

    def rays(self, u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Viewing directions (N, 3) in the vehicle frame: d = R·(1, −(u−u0)/fx, −(v−v0)/fy)."""
        u = np.asarray(u, dtype=np.float64).ravel()
        v = np.asarray(v, dtype=np.float64).ravel()
        local = np.stack([np.ones_like(u), -(u - self.u0) / self.fx, -(v - self.v0) / self.fy], axis=1)
        rays: NDArray[np.float64] = local @ self.rotation.T
        return rays

    def ground_points(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where pixels' rays meet the ground z = 0: vehicle (x, y) and ``valid`` (ray points down)."""
        shape = np.shape(u)
        d = self.rays(u, v)
        down = d[:, 2] < -1e-9
        lam = np.where(down, -self.z / np.where(down, d[:, 2], -1.0), np.nan)
        x = self.x + lam * d[:, 0]
        y = self.y + lam * d[:, 1]
        return x.reshape(shape), y.reshape(shape), down.reshape(shape)

    def horizon_row(self, u: float | np.ndarray) -> float | np.ndarray:
        """Image row v of the horizon (rays parallel to the ground) at column(s) u.

        From d_z = 0: R₂₀ − R₂₁(u − u0)/fx − R₂₂(v − v0)/fy = 0; for roll 0 this is
        v = v0 − fy·tan(pitch). Rows below it (larger v) see the ground.
        """
        r = self.rotation[2]
        v = self.v0 + self.fy * (r[0] - r[1] * (np.asarray(u, dtype=np.float64) - self.u0) / self.fx) / r[2]
        return float(v) if np.ndim(v) == 0 else v
