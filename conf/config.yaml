# One learning run. Override any key on the command line, e.g.
#   bodyschema-run robot=baltazar4 noise=real init=real selector=random steps=2000 seed=3
defaults:
  - _self_                       # first, so that method/ and experiment/ presets override these values
  - robot: baltazar
  - estimator: robust             # the best measured learner (docs/estimators.md); estimator=rls is the paper's
  - selector: random
  - noise: sim
  - init: sim
  - camera: none
  - sensor: point                # what is measured: point, pixel, stereo, baltazar_stereo, head_stereo, pose
  - head: free                   # free: the selector chooses the head too; servo: it centres the marker
  - world: sim                   # or world=dataset world.path=data.csv (recorded data)
  - compliance: none             # what the learner models of its bending: none, joint, lateral (docs/compliance.md)
  - method: null                 # a named estimator+selector pair, e.g. method=rls_direct
  - setup: null                  # a robot with its sensor, head and prior, e.g. setup=icub_upper (docs/body.md)
  - experiment: null             # a paper experiment preset, e.g. -m experiment=fig3_baltazar
  - override hydra/help: bodyschema   # bodyschema-run --help: groups, keys, usage
  - override hydra/launcher: local    # every core (joblib, n_jobs=-1), finished jobs skipped up front; hydra/launcher=slurm for a cluster
  - override hydra/sweeper: local     # Hydra's basic sweeper, checking only the jobs that will run

init:            # keys every init option takes (init=sim, real, doubled, nominal set the rest)
  axis_sd: null             # override the prior standard deviation of each axis component
  point_sd_m: null          # override the prior standard deviation of each point coordinate (m)
  orientation_sd_deg: 10.0  # the marker orientation's initial error and prior sd (sensor=pose), degrees
  blocks: null              # a tree's blocks with their own box: {pattern: [angle_deg, length_m]} (docs/body.md)

seed: 0          # one seed fixes the initial error, held-out set, noise and selector draws
steps: 200       # observations to learn from
max_robot_time_s: null  # or stop after the first step whose robot clock (robot_time_s, s) reaches this; steps stays the cap
eval_every: 10   # evaluate metrics every this many steps (step 0 and the last are always evaluated)
n_heldout: 500   # noise-free held-out configurations for the prediction error

converged:       # thresholds of converged-at in summary.csv (first step after which an error stays below)
  orient_err_deg: 2.0
  loc_err_m: 0.01
  pred_err_m: 0.01

resume: true     # skip a run whose directory already holds a complete result for the same config
progress: true   # a progress line per run (in place on a terminal, else every progress_every_s seconds)
progress_every_s: 10
checkpoint_every: 50  # steps between checkpoints; an interrupted run resumes from the last (same results)
overwrite: false # true: replace a finished run of another config in the same folder
strict: false    # true: a run whose diagnostics hold a warning exits with code 4 (after writing everything)

hydra:
  callbacks:
    sweep_progress:                         # a multirun says jobs done / total and time left after each job
      _target_: bodyschema.progress.SweepProgress
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [experiment, hydra.launcher.n_jobs, hydra.sweep.dir, progress, progress_every_s, resume, strict, checkpoint_every, overwrite]
  sweep:
    subdir: ${hydra:job.override_dirname}   # e.g. method=rls_direct,seed=3: stable, so sweeps resume
