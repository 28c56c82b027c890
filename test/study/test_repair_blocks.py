"""The frames-eliminated solve of the repair's joint fit against the same rows written out as one dense system."""

from __future__ import annotations

import numpy as np
import pytest

from mapval_ros.study.repair_blocks import Rows, solve_blocks


def _rows(seed: int, frames: int, ways: int, per_frame: int) -> Rows:
    rng = np.random.default_rng(seed)
    frame = np.repeat(np.arange(frames), per_frame)
    angle = rng.uniform(0.0, np.pi, len(frame))
    return Rows(
        way=rng.integers(0, ways, len(frame)),
        frame=frame,
        normal=np.stack([np.cos(angle), np.sin(angle)], axis=1),
        centre=rng.normal(0.0, 0.8, len(frame)),
        gps=rng.normal(0.0, 3.0, (frames, 2)),
        n_ways=ways,
        profile_weight=0.15**-2,
        prior_weight=1.0,
        gps_weight=3.0**-2,
        common_weight=10.0**-2,
    )


def _dense(rows: Rows) -> tuple[np.ndarray, np.ndarray]:
    """Columns: offsets, each frame's (east, north) change, the common error; one weighted row per observation."""
    n_o, n_f = rows.n_ways, len(rows.gps)
    cols = n_o + 2 * n_f + 2
    p = len(rows.way)
    a = np.zeros((p + n_o + 2 * n_f + 2, cols))
    b = np.zeros(len(a))
    r = np.arange(p)
    sp, sg = rows.profile_weight**0.5, rows.gps_weight**0.5
    a[r, rows.way] = sp
    a[r, n_o + 2 * rows.frame] = -rows.normal[:, 0] * sp
    a[r, n_o + 2 * rows.frame + 1] = -rows.normal[:, 1] * sp
    b[:p] = rows.centre * sp
    a[p + np.arange(n_o), np.arange(n_o)] = rows.prior_weight**0.5
    g = p + n_o + np.arange(2 * n_f)
    a[g, n_o + np.arange(2 * n_f)] = sg
    a[g, cols - 2 + np.arange(2 * n_f) % 2] = sg
    b[g] = rows.gps.ravel() * sg
    a[-2:, -2:] = np.eye(2) * rows.common_weight**0.5
    return a, b


@pytest.mark.parametrize(("seed", "frames", "ways", "per_frame"), [(1, 12, 5, 3), (2, 40, 17, 5), (3, 3, 1, 1)])
def test_the_blocks_solve_the_dense_system(seed: int, frames: int, ways: int, per_frame: int) -> None:
    rows = _rows(seed, frames, ways, per_frame)
    a, b = _dense(rows)
    n_o = rows.n_ways
    normal = a.T @ a
    inverse = np.linalg.inv(normal)
    x = inverse @ a.T @ b
    blocks = solve_blocks(rows)
    np.testing.assert_allclose(blocks.offset, x[:n_o], atol=1e-10)
    np.testing.assert_allclose(blocks.change.ravel(), x[n_o:-2], atol=1e-10)
    np.testing.assert_allclose(blocks.common, x[-2:], atol=1e-10)
    held = np.sqrt(np.diag(np.linalg.inv(normal[:-2, :-2]))[:n_o])  # the common error's columns left out
    np.testing.assert_allclose(blocks.offset_sigma, held, rtol=1e-9)
    gps = a[len(rows.way) + n_o : -2]
    hat = np.einsum("ij,jk,ik->i", gps, inverse, gps)
    np.testing.assert_allclose(blocks.gps_leverage.ravel(), hat, atol=1e-10)
    assert ((blocks.gps_leverage > 0) & (blocks.gps_leverage < 1)).all()
    change = n_o + 2 * np.arange(len(rows.gps))
    block = inverse[change[:, None, None] + np.arange(2)[:, None], change[:, None, None] + np.arange(2)]
    np.testing.assert_allclose(blocks.position_sigma, np.sqrt(np.linalg.eigvalsh(block)[:, -1]), rtol=1e-9)
