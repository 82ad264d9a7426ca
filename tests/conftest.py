import json
import os
from pathlib import Path

# One BLAS thread: the small matrices here gain nothing from threads, and results stay reproducible.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import bodyschema  # noqa: E402,F401  before any test imports numpy: the numeric kernels a run pins (bodyschema.numerics)

#: seconds each slow test took (``pytest -m slow --record-slow-durations`` rewrites it): the slow tests
#: run longest first, so that two workers finish together instead of one waiting on the last long test
SLOW_DURATIONS = Path(__file__).with_name("slow_durations.json")


def pytest_addoption(parser):
    parser.addoption("--record-slow-durations", action="store_true",
                     help=f"write each test's duration (setup + call) to {SLOW_DURATIONS.name}")  # fmt: skip


def _group(item) -> str:
    """The xdist group a test runs in (one worker runs a group's tests in turn), or the test itself."""
    marker = item.get_closest_marker("xdist_group")
    return f"group:{marker.args[0]}" if marker and marker.args else item.nodeid


def pytest_collection_modifyitems(config, items):
    if config.getoption("markexpr") != "slow" or not SLOW_DURATIONS.exists():
        return
    seconds = json.loads(SLOW_DURATIONS.read_text())
    unit_s: dict[str, float] = {}
    for item in items:  # a group's cost is its tests' total; an unknown test is assumed long (runs early)
        unit_s[_group(item)] = unit_s.get(_group(item), 0.0) + seconds.get(item.nodeid, 1e6)
    # a stable sort: a group's (and a module's) tests keep their order among themselves
    items.sort(key=lambda item: -unit_s[_group(item)])


_recorded: dict[str, float] = {}


def pytest_runtest_logreport(report):
    if report.when in ("setup", "call"):
        _recorded[report.nodeid] = _recorded.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session):
    if session.config.getoption("--record-slow-durations") and not hasattr(session.config, "workerinput"):
        SLOW_DURATIONS.write_text(json.dumps({k: round(v, 1) for k, v in sorted(_recorded.items())}, indent=1) + "\n")
