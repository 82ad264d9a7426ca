"""Which jobs of a sweep are already finished, decided in the sweep's own process before any worker starts.

A resumed sweep used to start a worker per job, compose its config there, and only then skip it
(400 finished jobs: about 2 minutes on 2 cores). The launcher ``hydra/launcher=local`` asks
:func:`finished_jobs` first and sends only the others to its workers.

A finished run's ``complete.json`` holds two digests of its config: ``config_sha256``, of the typed
:class:`~bodyschema.config.RunConfig` (the worker's own test, :func:`bodyschema.recorder.is_complete`), and
``job_sha256`` (:func:`job_digest`), of the composed config's resolved values. The second is what can be
computed for hundreds of jobs at once: jobs that differ only in plain keys (``seed=3``) share one
composition of their config-group choices by Hydra's loader, and each job's values are that
composition's with its plain values set as Hydra sets them after composing, then resolved. Everything here errs only towards running a
job: a job whose config does not compose, whose run folder is not the default ``override_dirname``, or
whose marker has no ``job_sha256`` (a run from before it existed) goes to a worker, which decides with
the typed digest (and adds the job digest to the marker for the next time).
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from bodyschema.results import read_marker

__all__ = ["job_digest", "values_digest", "finished_jobs", "DEFAULT_SUBDIR"]

#: the sweep subdir whose folder this module computes (conf/config.yaml's); another goes to the workers
DEFAULT_SUBDIR = "${hydra:job.override_dirname}"

#: top-level keys that control how a run is carried out, not what it computes (as the typed digest's)
_RUN_CONTROL = ("resume", "progress", "progress_every_s", "strict", "checkpoint_every", "overwrite")


def values_digest(values: dict) -> str:
    """SHA-256 of a config's resolved values (plain data), the hydra node and run-control keys left out."""
    kept = {k: v for k, v in values.items() if k != "hydra" and k not in _RUN_CONTROL}
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()


def _resolved(cfg: DictConfig) -> dict:
    """Every top-level key but hydra, resolved (interpolations reach the whole config)."""
    plain = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    return OmegaConf.to_container(plain, resolve=True)


def job_digest(cfg: DictConfig) -> str:
    """``job_sha256`` of a composed job config (what the worker writes into ``complete.json``)."""
    return values_digest(_resolved(cfg))


def _get(values: dict, dotted: str):
    """The value at a dotted key of plain data (KeyError where it is not there: Hydra would refuse the
    override, and the job is not decided here)."""
    node = values
    for key in dotted.split("."):
        node = node[key]
    return node


class _Composition:
    """One composition of a sweep's config-group choices, shared by its jobs: its raw values as one
    OmegaConf node, the plain keys its jobs have set (with their composed values, to set back), and how
    Hydra names a job's folder."""

    def __init__(self, cfg: DictConfig):
        self.raw = OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]))
        self.node = OmegaConf.create(self.raw)
        self.touched: dict[str, object] = {}
        self.naming = cfg.hydra.job.config.override_dirname
        self.subdir = OmegaConf.to_container(cfg.hydra.sweep)["subdir"]  # unresolved

    def values(self, plain) -> dict:
        """The resolved values of a job whose plain overrides are ``plain``: each set on the shared node
        as Hydra sets it (``OmegaConf.update``, merge), every other key a job set before back at its
        composed value. 3 ms a job, where a fresh node would take 30."""
        given = {o.key_or_group: o.value() for o in plain}
        for key, value in given.items():
            if isinstance(value, (dict, list)):  # a merge cannot be set back: a fresh node for this job
                fresh = OmegaConf.create(copy.deepcopy(self.raw))
                for k, v in given.items():
                    _get(self.raw, k)
                    OmegaConf.update(fresh, k, v, merge=True)
                return OmegaConf.to_container(fresh, resolve=True)
            if key not in self.touched:
                self.touched[key] = _get(self.raw, key)
        for key, composed in self.touched.items():
            OmegaConf.update(self.node, key, given.get(key, composed), merge=True)
        return OmegaConf.to_container(self.node, resolve=True)


def finished_jobs(master_config: DictConfig, config_loader,
                  job_overrides: Sequence[Sequence[str]]) -> list[tuple[Path | None, bool]]:  # fmt: skip
    """For each job (its override strings): its run folder (None where it is not computed here) and
    whether that folder holds a finished run of exactly the job's config that resumes (``resume=true``:
    the worker would skip it)."""
    from hydra._internal.config_loader_impl import get_overrides_dirname
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    is_group = config_loader.repository.group_exists
    sweep_dir = str(master_config.hydra.sweep.dir)
    compositions: dict[tuple, _Composition] = {}
    found: list[tuple[Path | None, bool]] = []
    for overrides in job_overrides:
        parsed = parser.parse_overrides(list(overrides))
        # a plain value, which Hydra sets after composing (not a group, not added, deleted or hydra's)
        plain = [o for o in parsed if not (o.is_hydra_override() or o.is_add() or o.is_delete() or o.is_force_add()
                                           or o.package is not None or is_group(o.key_or_group))]  # fmt: skip
        choices = tuple(o.input_line for o in parsed if o not in plain)
        try:
            if choices not in compositions:
                compositions[choices] = _Composition(config_loader.load_sweep_config(master_config, list(choices)))
            composition = compositions[choices]
            if composition.subdir != DEFAULT_SUBDIR:
                found.append((None, False))
                continue
            values = composition.values(plain)
            naming = composition.naming
            name = get_overrides_dirname(overrides=[o for o in parsed if not o.is_hydra_override()],
                                         exclude_keys=list(naming.exclude_keys), item_sep=naming.item_sep,
                                         kv_sep=naming.kv_sep)  # fmt: skip
        except Exception:  # a config that does not compose, or a key that is not there: its worker says why
            found.append((None, False))
            continue
        folder = Path(os.path.abspath(os.path.join(sweep_dir, name)))
        found.append((folder, bool(values.get("resume")) and read_marker(folder).get("job_sha256") == values_digest(values)))
    return found
