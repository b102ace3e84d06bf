"""Threads for the compiled E-step, which runs without the GIL.

One pool per process (made again after a fork), as many threads as the CPUs this process may
run on, at most :data:`MAX_THREADS`; the environment variable ``HSMM_DRAKE_THREADS`` sets the
number (1: no threads). Work is split into contiguous chunks of about equal size, and the
results come back in order, so a threaded E-step sums exactly what a serial one does.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

MAX_THREADS = 4
_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_pid: int | None = None


def n_threads() -> int:
    """The threads an E-step may use: ``HSMM_DRAKE_THREADS`` or the CPUs available (at most MAX_THREADS)."""
    text = os.environ.get("HSMM_DRAKE_THREADS", "").strip()
    if text:
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"HSMM_DRAKE_THREADS must be a positive integer, got {text!r}") from None
        if value < 1:
            raise ValueError(f"HSMM_DRAKE_THREADS must be a positive integer, got {text!r}")
        return value
    try:
        available = len(os.sched_getaffinity(0))
    except AttributeError:          # pragma: no cover - not Linux
        available = os.cpu_count() or 1
    return max(1, min(MAX_THREADS, available))


def chunks(sizes, n: int) -> list[range]:
    """Split the items of ``sizes`` into at most ``n`` contiguous ranges of about equal total size."""
    total, ranges, first, done = sum(sizes), [], 0, 0
    for i, size in enumerate(sizes):
        done += size
        if done * min(n, len(sizes)) >= total * (len(ranges) + 1) and len(ranges) < n - 1:
            ranges.append(range(first, i + 1))
            first = i + 1
    if first < len(sizes):
        ranges.append(range(first, len(sizes)))
    return ranges


def map_in_threads(function, items) -> list:
    """``[function(item) for item in items]``, the items shared among the pool's threads (the
    calling thread runs the first)."""
    items = list(items)
    if len(items) <= 1:
        return [function(item) for item in items]
    pool = _shared_pool()
    futures = [pool.submit(function, item) for item in items[1:]]
    first = function(items[0])
    return [first] + [f.result() for f in futures]


def _shared_pool() -> ThreadPoolExecutor:
    global _pool, _pool_pid
    with _lock:
        if _pool is None or _pool_pid != os.getpid():
            _pool = ThreadPoolExecutor(max_workers=max(1, MAX_THREADS - 1), thread_name_prefix="hsmm-estep")
            _pool_pid = os.getpid()
        return _pool
