"""The arithmetic of the dense search: DFT cross-correlation, a parabola's vertex, a pose turned about a point.

Kept apart from the search's strategy because each piece is exact arithmetic: the
correlation equals the validator's dice at every shifted pose, cell for cell
(``test/localize/test_localize.py``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def parabola_vertex(left: float, centre: float, right: float) -> float:
    """Vertex offset (in steps, within ±½) of the parabola through three equally spaced scores."""
    curvature = left - 2.0 * centre + right
    if not (curvature < 0.0 and math.isfinite(curvature)):
        return 0.0
    return float(min(0.5, max(-0.5, 0.5 * (left - right) / curvature)))  # finite: np.clip's numbers, without its cost


def rotate_about(x: float, y: float, yaw: float, turn: float, pivot: tuple[float, float]) -> tuple[float, float, float]:
    """The pose (x, y, yaw) turned by ``turn`` about the point ``pivot`` of its vehicle frame (which stays put)."""
    c, s = math.cos(yaw), math.sin(yaw)
    wx, wy = x + c * pivot[0] - s * pivot[1], y + s * pivot[0] + c * pivot[1]
    c, s = math.cos(yaw + turn), math.sin(yaw + turn)
    return wx - (c * pivot[0] - s * pivot[1]), wy - (s * pivot[0] + c * pivot[1]), yaw + turn


class Correlator:
    """Cross-correlations of images of one size with templates of one size, through ``cv2.dft``.

    corr(u, v) = Σ template[i, j]·image[i + u, j + v] for every shift with the
    template inside the image: the product of the image's spectrum with the
    conjugate template spectrum, inverted. Spectra are zero-padded to a fast DFT
    size at least the image size, so no shift wraps around. With ``rows_out_only``
    the inverse DFT computes only the output's rows (``cv2.dft``'s ``nonzeroRows``):
    half the time of a full inverse when they are a few of the spectrum's rows (the
    fine search's 7 of 192), its rounding not always bit for bit the full one's.
    """

    def __init__(
        self, image_shape: tuple[int, int], template_shape: tuple[int, int], rows_out_only: bool = False
    ) -> None:
        self.out_shape = (image_shape[0] - template_shape[0] + 1, image_shape[1] - template_shape[1] + 1)
        self._rows = self.out_shape[0] if rows_out_only else 0
        self._buffer = np.zeros(
            (cv2.getOptimalDFTSize(image_shape[0]), cv2.getOptimalDFTSize(image_shape[1])), dtype=np.float32
        )
        self._held: tuple[int, ...] = (0, 0)

    def spectrum(self, array: np.ndarray) -> np.ndarray:
        if array.shape != self._held:  # the padding beyond an array of the last one's shape is still zero
            self._buffer[:] = 0.0
            self._held = array.shape
        self._buffer[: array.shape[0], : array.shape[1]] = array
        return cv2.dft(self._buffer)

    def correlate(self, image_spectrum: np.ndarray, template_spectrum: np.ndarray) -> np.ndarray:
        product = cv2.mulSpectrums(image_spectrum, template_spectrum, 0, conjB=True)
        full = cv2.dft(product, flags=cv2.DFT_INVERSE | cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT, nonzeroRows=self._rows)
        return full[: self.out_shape[0], : self.out_shape[1]]
