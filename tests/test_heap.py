"""robot.heap: the C heap's free pages go back to the system when a long job's step is done, and only then."""

import subprocess
import sys

CODE = """
import numpy as np
from robot.heap import release_free_memory

def rss():
    return int(open('/proc/self/status').read().split('VmRSS:')[1].split()[0]) / 1024

big = np.ones(2**21)  # 16 MB, mapped and freed: glibc then serves arrays up to that size from its heap
del big
kept = [np.ones(2**17) for _ in range(300)]  # 300 arrays of 1 MB on the heap, every page touched
kept = kept[::10]  # 270 MB freed in holes between the arrays kept: free, but resident
before = rss()
release_free_memory(10)  # a short piece of work: nothing to give back
small = rss()
release_free_memory(10**6)
after = rss()
print(before, small, after)
"""


def test_a_long_jobs_free_heap_pages_are_given_back():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True).stdout
    before, small, after = map(float, out.split())
    assert before - small < 20  # (MB) below LONG_ROWS the heap is left as it is
    assert before - after > 200  # most of the 270 MB freed in holes is no longer resident
