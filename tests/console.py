"""What ``bodyschema-run`` prints when it refuses a command line, found without starting a process.

The console script prints :func:`bodyschema.runner.error_line` of the exception that stops it: either
the command line's own checks before Hydra starts (:func:`bodyschema.runner.refusal`) or the run's,
when it builds its world and components. Tests of many messages ask here (0.5–2 s each instead of a
process's 5 s of start-up); ``test_trust.py::test_the_console_prints_the_refusal_line_and_exits_2``
checks that the console prints exactly this line, alone, and exits with 2.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

from bodyschema.config import RunConfig
from bodyschema.estimators import NumericalError
from bodyschema.runner import error_line, refusal, run
from bodyschema.selectors import NoVisibleConfiguration


def refusal_line(args: list[str], out: Path) -> str:
    """The one error line ``bodyschema-run ARGS`` prints; fails the test if ARGS would run."""
    line = refusal(list(args))
    if line is None:  # passes the command line's checks: the run refuses it when it starts
        overrides = [a for a in args if a != "-m" and not a.startswith("hydra.")]
        with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
            cfg = RunConfig.from_dictconfig(compose(config_name="config", overrides=overrides))
        with pytest.raises((ValueError, NoVisibleConfiguration, NumericalError)) as refused:
            run(cfg, out)
        line = error_line(refused.value)
    assert "\n" not in line, line
    return line
