"""A resumed sweep decides which jobs are finished before any worker starts (bodyschema.resume, the
launcher hydra/launcher=local): the shortcut's digest of each job must be the digest of the job's own
composition, whatever order the jobs come in, and anything it cannot decide goes to a worker."""

import json

import pytest
from hydra import initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode

from bodyschema.results import COMPLETE_MARKER
from bodyschema.resume import finished_jobs, job_digest

# jobs that differ in groups (method), in plain keys (seed, a float, a nested key) and in which plain keys
# they set at all: after "seed=5" the next job of the same groups without seed must get the composed seed
JOBS = [
    ["method=rls_random", "seed=5", "steps=7"],
    ["method=rls_random", "steps=7"],
    ["method=rls_random", "seed=2", "steps=7", "noise.measurement_var_m2=0.0004"],
    ["method=robust_direct", "seed=5", "steps=7", "selector.max_evals=30"],
    ["method=robust_direct", "steps=7"],
    ["method=rls_random", "steps=7", "converged={orient_err_deg: 3.0, loc_err_m: 0.02, pred_err_m: 0.02}"],
]


@pytest.fixture()
def loader_and_master(tmp_path):
    with initialize_config_module(config_module="bodyschema.conf", version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        yield loader, loader.load_configuration("config", [f"hydra.sweep.dir={tmp_path}"], RunMode.MULTIRUN)


def _finish(folder, marker: dict):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / COMPLETE_MARKER).write_text(json.dumps(marker) + "\n")


def test_every_job_whose_marker_holds_its_own_composed_digest_is_finished_and_no_other(loader_and_master, tmp_path):
    loader, master = loader_and_master
    digests = [job_digest(loader.load_sweep_config(master, job)) for job in JOBS]
    assert len(set(digests)) == len(JOBS)  # every job's config differs from every other's
    folders = [folder for folder, _ in finished_jobs(master, loader, JOBS)]
    assert [f.name for f in folders] == [",".join(sorted(job)) for job in JOBS]  # Hydra's override_dirname
    assert all(f.parent == tmp_path for f in folders)
    assert [done for _, done in finished_jobs(master, loader, JOBS)] == [False] * len(JOBS)  # nothing run yet
    for folder, digest in zip(folders, digests):
        _finish(folder, {"config_sha256": "x", "job_sha256": digest})
    assert [done for _, done in finished_jobs(master, loader, JOBS)] == [True] * len(JOBS)
    # in the reverse order too (the shared composition sets back what an earlier job changed)
    assert [done for _, done in finished_jobs(master, loader, JOBS[::-1])] == [True] * len(JOBS)
    # a marker of another config, a marker from before job digests, no marker: each job runs
    _finish(folders[1], {"config_sha256": "x", "job_sha256": digests[0]})
    _finish(folders[2], {"config_sha256": "x"})
    (folders[3] / COMPLETE_MARKER).unlink()
    assert [done for _, done in finished_jobs(master, loader, JOBS)] == [True, False, False, False, True, True]


def test_what_the_shortcut_cannot_decide_goes_to_a_worker(loader_and_master, tmp_path):
    loader, master = loader_and_master
    job = ["method=rls_random", "steps=7"]
    (folder, _), = finished_jobs(master, loader, [job])
    _finish(folder, {"job_sha256": job_digest(loader.load_sweep_config(master, job))})
    assert finished_jobs(master, loader, [job]) == [(folder, True)]
    # resume=false reruns it; a key that is not in the config and a group option that does not exist are
    # the worker's to refuse in one line
    assert finished_jobs(master, loader, [job + ["resume=false"]])[0][1] is False
    assert finished_jobs(master, loader, [job + ["no_such_key=1"], ["method=no_such_method"]]) == [(None, False)] * 2


def test_deleted_and_force_added_keys_are_composed_and_another_subdir_goes_to_the_workers(loader_and_master, tmp_path):
    loader, master = loader_and_master
    jobs = [["method=rls_random", "steps=7", "~selector.max_tries"], ["method=rls_random", "++steps=8"]]
    for job in jobs:
        (folder, _), = finished_jobs(master, loader, [job])
        _finish(folder, {"job_sha256": job_digest(loader.load_sweep_config(master, job))})
    assert [done for _, done in finished_jobs(master, loader, jobs)] == [True, True]
    # a sweep whose run folders are not named by override_dirname: not decided here, even where a folder of
    # that name holds the job's finished run
    other = loader.load_configuration("config", [f"hydra.sweep.dir={tmp_path}", "hydra.sweep.subdir=${hydra.job.num}"],
                                      RunMode.MULTIRUN)  # fmt: skip
    assert finished_jobs(other, loader, jobs[1:]) == [(None, False)]
