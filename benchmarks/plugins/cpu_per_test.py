"""A pytest plugin: the CPU seconds of every test (its process and the child processes it waited
for), written per worker to ``$BIOBOT_TEST_CPU_DIR/cpu-<pid>.json`` (bench_tests.py reads them)."""

import collections
import json
import os
import resource

import pytest

_seconds: collections.Counter = collections.Counter()


def _cpu_s() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    t0 = _cpu_s()
    yield
    _seconds[item.nodeid] += _cpu_s() - t0


def pytest_sessionfinish(session):
    folder = os.environ.get("BIOBOT_TEST_CPU_DIR")
    if folder:
        with open(os.path.join(folder, f"cpu-{os.getpid()}.json"), "w") as f:
            json.dump(_seconds, f)
