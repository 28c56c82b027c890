"""Allocator tuning for large buffers (glibc ``mallopt``): the converter's and the study's processes and workers."""

from __future__ import annotations

import ctypes

#: glibc's mallopt parameters and the values :func:`keep_freed_buffers` sets.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_BYTES, _TRIM_THRESHOLD_BYTES = 32 << 20, 256 << 20


def keep_freed_buffers() -> None:
    """Let glibc reuse freed image-sized buffers instead of returning them to the kernel.

    By default glibc maps each multi-megabyte buffer (a decoded image, its CDR
    bytes) with mmap and unmaps it when freed, so every frame faults in fresh
    zeroed pages again; on a VM that hands freed memory back to the host that
    costs more than the copies themselves (``bench/convert_bench.py``); the
    study's map repair, whose profiles measure every frame's cells at once (tens
    of megabytes of arrays a pass), spent a quarter of its time so. A
    process-wide setting: it only makes freed memory (≤ 256 MB) stay in the
    heap for reuse. Without glibc (no ``mallopt``) nothing changes.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
    mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES)
