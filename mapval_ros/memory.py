"""Allocator tuning for large buffers (glibc ``mallopt``): the node's, the converter's and the study's processes.

By default glibc maps each multi-megabyte buffer (a decoded image, its CDR bytes,
rclpy's C message, ``bytes`` and ``array.array`` of an ``Image``) with mmap and
unmaps it when freed, and gives free memory at the heap's top back to the
kernel, so the next frame's buffers are new pages the kernel must fault in and
zero: about 1500 page faults per 2048×1024 mono8 frame in the node, half of
what a subscriber that does nothing spends a frame; in the converter more than
the copies themselves (``bench/convert_bench.py``); in the study's map repair,
whose profiles measure every frame's cells at once (about 100 MB of arrays a
measure), a fifth of its time (docs/benchmarks.md). With an mmap threshold above
the largest buffer and a trim threshold above what a frame frees, the same heap
pages are reused: a process keeps its peak heap instead of returning and
refaulting it. Other C libraries than glibc have no ``mallopt``; there nothing
changes.
"""

from __future__ import annotations

import ctypes

#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: Chunks up to this size come from the heap (glibc's largest allowed mmap threshold on 64-bit: HEAP_MAX_SIZE / 2).
MMAP_THRESHOLD_BYTES = 32 << 20
#: Free memory at the heap's top is given back to the kernel only above this: what a batch process (converter,
#: study) frees between its steps.
TRIM_THRESHOLD_BYTES = 256 << 20
#: The node's: a frame frees far less (its 6 MiB overlays at most), and a monitor beside a perception stack keeps
#: no more than it needs.
NODE_TRIM_THRESHOLD_BYTES = 64 << 20


def keep_freed_buffers(trim_threshold_bytes: int = TRIM_THRESHOLD_BYTES) -> bool:
    """Set the thresholds for the whole process (call once, early: before ROS starts in the node); False where
    malloc has no mallopt or refuses them."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mmap_set = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    trim_set = mallopt(_M_TRIM_THRESHOLD, trim_threshold_bytes)
    return bool(mmap_set and trim_set)
