"""cityseam.core.heap: freed large arrays are reused inside retained_heap, and the defaults come back."""
import resource

import numpy as np
import pytest

from cityseam.core import heap

pytestmark = pytest.mark.skipif(not heap.available(), reason="not glibc")

N = 256 * 2 ** 20  # bytes: far above glibc's largest mmap threshold (32 MiB)


def _faults_of_next_array() -> int:
    """Minor page faults of making and filling an N-byte array right after another was freed."""
    a = np.ones(N, dtype=np.uint8)
    del a
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    b = np.empty(N, dtype=np.uint8)
    b.fill(1)
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0


def test_inside_a_freed_array_serves_the_next_one_without_page_faults_and_outside_it_does_not():
    outside = _faults_of_next_array()  # a fresh mapping: at least one fault per (huge) page
    assert outside >= N // (2 * 2 ** 20)
    with heap.retained_heap():
        inside = _faults_of_next_array()
        with heap.retained_heap():  # nested: the outer use still holds
            pass
        after_inner = _faults_of_next_array()
    after = _faults_of_next_array()
    assert inside * 10 < outside
    assert after_inner * 10 < outside
    assert after >= N // (2 * 2 ** 20)  # the defaults are back: a fresh mapping again


def test_the_free_memory_is_given_back_when_it_ends():
    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * resource.getpagesize()

    with heap.retained_heap():
        a = np.ones(N, dtype=np.uint8)
        held = rss()
        del a
        kept = rss()
    given_back = rss()
    assert kept > held - N // 4  # freed, but the pages stay with the process inside
    assert given_back < kept - N // 2  # malloc_trim returned them
