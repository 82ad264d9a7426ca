"""Estimators and selectors as components: what the Learner builds from class defaults is what the
runner builds from conf/ (a changed default in either is caught)."""

import importlib
import inspect
from pathlib import Path

import pytest
from omegaconf import OmegaConf

CONF = Path(__file__).resolve().parents[1] / "conf"
OPTIONS = [(g, p.stem) for g in ("estimator", "selector") for p in sorted((CONF / g).glob("*.yaml"))]


@pytest.mark.parametrize("group, option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_a_components_defaults_are_its_config_files(group, option):
    """The Learner builds components from their class defaults, the runner from conf/: the two must agree,
    so that the API and the command line learn the same way."""
    doc = OmegaConf.to_container(OmegaConf.load(CONF / group / f"{option}.yaml"), resolve=False)
    module, _, name = doc.pop("_target_").rpartition(".")
    parameters = inspect.signature(getattr(importlib.import_module(module), name)).parameters
    doc.pop("name")
    checked = 0
    for key, value in doc.items():
        if isinstance(value, str) and value.startswith("${"):
            continue  # interpolated from the run (the seed)
        if key == "batch_size":  # every selector's, set by build_selector: the class attribute's default
            from bodyschema.selectors import Selector

            assert value == Selector.batch_size == 1
            checked += 1
            continue
        default = parameters[key].default
        if key == "criterion_params":  # every key null: the criterion's own defaults, as with None
            assert default is None and all(v is None for v in value.values()), key
        else:
            assert (list(default) if isinstance(default, tuple) else default) == value, key
        checked += 1
    assert checked == len([k for k, v in doc.items() if not (isinstance(v, str) and v.startswith("${"))]) > 0
