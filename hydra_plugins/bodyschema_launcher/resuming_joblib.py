"""``hydra/launcher=local`` (bodyschema's default): Hydra's joblib launcher on every core, but the jobs of
a resumed sweep that are already finished are skipped in the sweep's own process, before any worker
starts (:mod:`bodyschema.resume`); only the others go to joblib. Each skipped job prints the line its
worker would have printed, ``…/metrics.csv (complete, skipped)``.

``hydra/sweeper=local`` (the default too): Hydra's basic sweeper, which composes every job once to check
it before launching (0.35 s a job: two minutes of a resumed sweep of 400), checking only the unfinished.
"""

from collections.abc import Sequence
from dataclasses import dataclass

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper, BasicSweeperConf
from hydra.core.config_store import ConfigStore
from hydra.core.utils import JobReturn, JobStatus
from hydra_plugins.hydra_joblib_launcher.config import JobLibLauncherConf
from hydra_plugins.hydra_joblib_launcher.joblib_launcher import JoblibLauncher


class ResumingJoblibLauncher(JoblibLauncher):
    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        from hydra_plugins.hydra_joblib_launcher import _core

        from bodyschema.progress import note_sweep_jobs
        from bodyschema.resume import finished_jobs

        found = finished_jobs(self.config, self.hydra_context.config_loader, job_overrides)
        for folder, finished in found:
            if finished:
                print(f"{folder / 'metrics.csv'} (complete, skipped)", flush=True)
        note_sweep_jobs(self.config.hydra.sweep.dir, [folder for folder, _ in found],
                        sum(finished for _, finished in found))  # fmt: skip
        pending = [overrides for overrides, (_, finished) in zip(job_overrides, found) if not finished]
        launched = iter(_core.launch(self, pending, initial_job_idx) if pending else [])
        return [JobReturn(overrides=list(overrides), working_dir=str(folder), status=JobStatus.COMPLETED)
                if finished else next(launched) for overrides, (folder, finished) in zip(job_overrides, found)]  # fmt: skip


@dataclass
class ResumingJoblibLauncherConf(JobLibLauncherConf):
    _target_: str = "hydra_plugins.bodyschema_launcher.resuming_joblib.ResumingJoblibLauncher"


ConfigStore.instance().store(group="hydra/launcher", name="local", node=ResumingJoblibLauncherConf,
                             provider="bodyschema")  # fmt: skip


class ResumingSweeper(BasicSweeper):
    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        """Hydra's check that each job composes, for the jobs that will run (a finished one composed when it ran)."""
        from bodyschema.resume import finished_jobs

        found = finished_jobs(self.config, self.hydra_context.config_loader, batch)
        super().validate_batch_is_legal([overrides for overrides, (_, done) in zip(batch, found) if not done])


@dataclass
class ResumingSweeperConf(BasicSweeperConf):
    _target_: str = "hydra_plugins.bodyschema_launcher.resuming_joblib.ResumingSweeper"


ConfigStore.instance().store(group="hydra/sweeper", name="local", node=ResumingSweeperConf, provider="bodyschema")


def register() -> None:
    """Make the plugin known to Hydra even where its scan cannot list it: an editable install (PEP 660)
    serves ``hydra_plugins.bodyschema_launcher`` through an import hook that ``pkgutil.walk_packages``
    does not see (hydra issue #2359). Called when ``bodyschema.conf`` is imported."""
    from hydra.core.plugins import Plugins

    Plugins.instance().register(ResumingJoblibLauncher)
    Plugins.instance().register(ResumingSweeper)
