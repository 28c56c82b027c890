"""The joint fit's normal equations with the frames' unknowns eliminated, so a study of thousands of frames solves.

The fit (:mod:`.repair_solve`) has a few unknowns shared by all frames (the
fitted ways' offsets and the GPS's common error: ``k`` of them) and two per frame
(its position change). A row involves at most one way and one frame, so the
normal matrix is ``[[A, B], [Bᵀ, F]]`` with ``F`` block diagonal, one 2×2 block
per frame. Written out as one dense system, its rows × columns grow with the
frames squared and its inverse with their cube: 800 frames took 15 s of CPU per
solve and 245 MiB of rows, the paper's 3475 frames would take gigabytes and
hours. Eliminating the frames (the Schur complement ``S = A − B F⁻¹ Bᵀ``, ``k``
square) solves the same equations exactly in time linear in the frames, and
gives what the fit needs of the inverse: the offsets' σ, each frame's 2×2
block (its position's covariance) and the GPS rows' leverages (the diagonal of
the hat matrix).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .repair_pairs import ranges


@dataclass(frozen=True)
class Rows:
    """The fit's weighted observations, by kind (weights are 1/σ²).

    Profiles: ``offset[way] − normal · change[frame] = centre`` (weight ``profile_weight``); the ways' prior
    ``offset = 0`` (``prior_weight``); per frame and axis the fix ``change + common = gps`` (``gps_weight``); the
    common error's prior ``common = 0`` (``common_weight``).
    """

    way: NDArray[np.int64]
    frame: NDArray[np.int64]
    normal: NDArray[np.float64]
    centre: NDArray[np.float64]
    gps: NDArray[np.float64]
    n_ways: int
    profile_weight: float
    prior_weight: float
    gps_weight: float
    common_weight: float


@dataclass(frozen=True)
class BlockSolution:
    """The offsets (per fitted way), the common error (east, north), each frame's change (frames × 2), the offsets'
    σ with the common error held (how well the frames place a way against the others), each GPS row's leverage
    (frames × 2: the share of the fix the fit follows) and each frame's position σ (m) along the direction the fit
    knows it worst (the larger axis of its covariance: along the only road a frame sees, what its fix says)."""

    offset: NDArray[np.float64]
    common: NDArray[np.float64]
    change: NDArray[np.float64]
    offset_sigma: NDArray[np.float64]
    gps_leverage: NDArray[np.float64]
    position_sigma: NDArray[np.float64]


def _pairs(frame: NDArray[np.int64], n_f: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Every ordered pair (i, j) of entries of the same frame: where a frame's block meets the shared unknowns."""
    order = np.argsort(frame, kind="stable")
    count = np.bincount(frame, minlength=n_f)
    repeats = count[frame[order]]
    first = (np.cumsum(count) - count)[frame[order]]
    return np.repeat(order, repeats), order[ranges(first, repeats)]


def solve_blocks(rows: Rows) -> BlockSolution:
    """The least-squares solution of ``rows`` and the parts of the inverse the fit reads, frames eliminated.

    ``B`` is held as its entries: per profile (its way, its frame, ``−normal`` weighted) and per frame and axis
    (the common error's row): a frame's 2×2 block meets only these, so ``B F⁻¹ Bᵀ`` and the inverse's frame
    blocks are sums over pairs of one frame's entries.
    """
    n_o, n_f = rows.n_ways, len(rows.gps)
    k = n_o + 2
    wp, wg = rows.profile_weight, rows.gps_weight
    frames = np.arange(n_f)
    entry_row = np.concatenate([rows.way, np.full(n_f, n_o), np.full(n_f, n_o + 1)])
    entry_frame = np.concatenate([rows.frame, frames, frames])
    entry = np.concatenate([-rows.normal * wp, np.tile([wg, 0.0], (n_f, 1)), np.tile([0.0, wg], (n_f, 1))])
    f = np.zeros((n_f, 2, 2))
    np.add.at(f, rows.frame, rows.normal[:, :, None] * rows.normal[:, None, :] * wp)
    f += np.eye(2) * wg
    f_inv = np.asarray(np.linalg.inv(f), dtype=np.float64)
    u = np.einsum("iab,ib->ia", f_inv[entry_frame], entry)  # F⁻¹ Bᵀ, entry by entry
    i, j = _pairs(entry_frame, n_f)
    s = np.zeros((k, k))
    s[np.arange(n_o), np.arange(n_o)] = np.bincount(rows.way, minlength=n_o) * wp + rows.prior_weight
    s[[n_o, n_o + 1], [n_o, n_o + 1]] = n_f * wg + rows.common_weight
    np.add.at(s, (entry_row[i], entry_row[j]), -np.einsum("ia,ia->i", entry[i], u[j]))  # S = A − B F⁻¹ Bᵀ
    rhs_f = rows.gps * wg
    np.add.at(rhs_f, rows.frame, -rows.normal * (rows.centre * wp)[:, None])
    rhs_w = np.concatenate([np.bincount(rows.way, weights=rows.centre, minlength=n_o) * wp, rows.gps.sum(0) * wg])
    y = np.einsum("fab,fb->fa", f_inv, rhs_f)
    rhs_w -= np.bincount(entry_row, weights=np.einsum("ia,ia->i", entry, y[entry_frame]), minlength=k)
    s_inv = np.asarray(np.linalg.inv(s), dtype=np.float64)
    x_w = s_inv @ rhs_w
    pulled = np.zeros((n_f, 2))
    np.add.at(pulled, entry_frame, entry * x_w[entry_row][:, None])
    change = np.einsum("fab,fb->fa", f_inv, rhs_f - pulled)
    pairs = _Pairs(entry_row, entry_frame, u, i, j)
    covariance = _frame_covariance(f_inv, pairs, s_inv)
    leverage = _leverage(covariance, pairs, s_inv, n_o) * wg
    position_sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(covariance)[:, -1], 0.0))
    return BlockSolution(x_w[:n_o], x_w[n_o:], change, _offset_sigma(s_inv, n_o), leverage, position_sigma)


def _offset_sigma(s_inv: NDArray[np.float64], n_o: int) -> NDArray[np.float64]:
    """σ of the offsets with the common error held: the diagonal of the inverse of S's offset block, from S⁻¹
    (the block inverse: ``P_oo − P_oc P_cc⁻¹ P_co``), without a second inversion."""
    p_oc = s_inv[:n_o, n_o:]
    held = np.einsum("ia,ab,ib->i", p_oc, np.linalg.inv(s_inv[n_o:, n_o:]), p_oc)
    sigma: NDArray[np.float64] = np.sqrt(np.diag(s_inv)[:n_o] - held)
    return sigma


@dataclass(frozen=True)
class _Pairs:
    """``B``'s entries (row of the shared unknowns, frame, ``F⁻¹ Bᵀ`` as ``u``) and the pairs (i, j) of one frame's."""

    row: NDArray[np.int64]
    frame: NDArray[np.int64]
    u: NDArray[np.float64]
    i: NDArray[np.int64]
    j: NDArray[np.int64]


def _frame_covariance(f_inv: NDArray[np.float64], pairs: _Pairs, s_inv: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each frame's 2×2 block of the inverse (frames × 2 × 2): ``F⁻¹ + G S⁻¹ Gᵀ``, a sum over pairs of the frame's
    entries; the weights are 1/σ², so it is the covariance of the frame's position change."""
    i, j, u, row = pairs.i, pairs.j, pairs.u, pairs.row
    covariance = f_inv.copy()
    np.add.at(covariance, pairs.frame[i], u[i][:, :, None] * u[j][:, None, :] * s_inv[row[i], row[j]][:, None, None])
    return covariance


def _leverage(
    covariance: NDArray[np.float64], pairs: _Pairs, s_inv: NDArray[np.float64], n_o: int
) -> NDArray[np.float64]:
    """Each GPS row's ``a (NᵀN)⁻¹ aᵀ`` over its weight (frames × 2): its frame's diagonal of the inverse
    (:func:`_frame_covariance`), twice its frame × common entry (``−G S⁻¹``) and the common error's own (``S⁻¹``)."""
    n_f = len(covariance)
    u, row = pairs.u, pairs.row
    inverse = np.einsum("faa->fa", covariance)
    across = np.zeros((n_f, 2))
    np.add.at(across, pairs.frame, -u * s_inv[row][:, [n_o, n_o + 1]])
    diagonal = np.diag(s_inv)[[n_o, n_o + 1]]
    leverage: NDArray[np.float64] = inverse + 2.0 * across + diagonal
    return leverage
