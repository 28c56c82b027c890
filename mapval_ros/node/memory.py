"""Keep freed image buffers in the process's heap, so that each 2 MiB frame does not fault in fresh pages.

rclpy takes every ``sensor_msgs/Image`` through buffers of its own: the C message
rmw deserialises into, a ``bytes`` object, the ``array.array`` of ``data``; each
is allocated and freed per message. glibc's malloc gives a freed chunk of
megabytes back to the kernel (an mmap'd chunk, or a heap top above the trim
threshold), so the next frame's buffers are new pages the kernel must fault in
and zero: about 1500 page faults per 2048×1024 mono8 frame, half of what a
subscriber that does nothing spends per frame (measured in docs/benchmarks.md,
node section). With an mmap threshold above the largest buffer (a 6 MiB rgb8
overlay) and a trim threshold above what a frame frees, the same heap pages are
reused frame after frame: the process keeps its peak heap (tens of MiB) instead
of returning and refaulting it 30 times a second.

Other C libraries than glibc have no ``mallopt``; there nothing changes.
"""

from __future__ import annotations

import ctypes

#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: Chunks up to this size come from the heap (glibc's largest allowed mmap threshold on 64-bit: HEAP_MAX_SIZE / 2).
MMAP_THRESHOLD_BYTES = 32 << 20
#: Free memory at the heap's top is given back to the kernel only above this.
TRIM_THRESHOLD_BYTES = 64 << 20


def keep_freed_memory() -> bool:
    """Set the thresholds for the whole process (call once, before ROS starts); False where malloc has no mallopt."""
    mallopt = getattr(ctypes.CDLL(None), "mallopt", None)
    if mallopt is None:
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mmap_set = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    trim_set = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    return bool(mmap_set and trim_set)
