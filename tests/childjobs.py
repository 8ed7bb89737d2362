"""Jobs for tests/test_child.py, run in a child process."""
import os

from cityseam.core.child import report_progress


def double(arrays, params):
    report_progress(0.5, "doubling")
    return {"y": arrays["x"] * params["factor"], "info": {"n": int(len(arrays["x"]))}}


def crash(arrays, params):
    print("about to crash", flush=True)
    os.abort()
