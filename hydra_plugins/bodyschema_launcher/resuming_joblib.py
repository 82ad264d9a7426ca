"""``hydra/launcher=local`` (bodyschema's default): Hydra's joblib launcher on every core, but the jobs of
a resumed sweep that are already finished are skipped in the sweep's own process, before any worker
starts (:mod:`bodyschema.resume`); only the others go to joblib. Each skipped job prints the line its
worker would have printed, ``…/metrics.csv (complete, skipped)``.
"""

from collections.abc import Sequence
from dataclasses import dataclass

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


def register() -> None:
    """Make the plugin known to Hydra even where its scan cannot list it: an editable install (PEP 660)
    serves ``hydra_plugins.bodyschema_launcher`` through an import hook that ``pkgutil.walk_packages``
    does not see (hydra issue #2359). Called when ``bodyschema.conf`` is imported."""
    from hydra.core.plugins import Plugins

    Plugins.instance().register(ResumingJoblibLauncher)
