# `bodyschema-run --help`: what the runner does, its config groups and the composed config.
app_name: bodyschema-run
header: |-
  ${hydra.help.app_name}: a robot learns its own kinematic model (body schema) from observations of its
  hand and chooses the next arm configuration that teaches it most (Martinez-Cantin, Lopes & Montesano,
  ICRA 2010). One run writes metrics.csv, joints.csv, timing.csv, summary.csv, model.yaml, model.urdf
  and diagnostics.json into its run directory; -m runs a sweep (one job per combination).

  Usage: bodyschema-run [GROUP=OPTION ...] [KEY=VALUE ...]          one run
         bodyschema-run -m experiment=fig3_baltazar                 a paper preset (20 seeds per method)
         bodyschema-run -m 'seed=range(0,20)' selector=random,direct  any sweep
footer: |-
  Groups:
    robot       the true robot (simulation) or the prior model (recorded data)
    estimator   the learner: robust (the default: EKF with re-solves and noise from the data), rls (the
                paper's EKF), ukf, batch (MAP / Levenberg-Marquardt), hersch, sgd
    selector    how the next configuration is chosen: random, direct (DIRECT-L), pool, bayesopt
    method      a named estimator+selector pair (rls_direct, ...), as the presets sweep them
    noise       measurement noise (m^2), stabilising state noise and the simulated sensor
    init        the learner's initial error and prior covariance
    camera      which configurations can be observed (a field-of-view cone)
    sensor      what is measured: point (3-D), pixel, stereo, baltazar_stereo, head_stereo, pose
    head        free (the selector chooses the head too) or servo (the head centres the marker first)
    world       sim (simulated robot; world.compliance.joint_deg= makes it bend) or dataset (world.path= a
                recorded CSV; world.align, world.units)
    compliance  what the learner models of the body bending under gravity: none, joint, lateral
    setup       a tree robot with its sensor, head and prior: dual_arm, humanoid, icub_upper, ...
    experiment  the paper's experiments (and whole_body, compliance) as sweep presets

  Main keys: seed, steps, eval_every, n_heldout, converged.{orient_err_deg,loc_err_m,pred_err_m},
  resume, progress, progress_every_s, checkpoint_every, overwrite, strict; any key of the config below, e.g. selector.max_evals=2000.
  Shell completion: eval "$$(bodyschema-run -sc install=bash)".  More: README.md and docs/.
template: |-
  ${hydra.help.header}

  == Config groups (GROUP=OPTION) ==
  $APP_CONFIG_GROUPS

  == The composed config (with the options chosen above) ==
  $CONFIG

  ${hydra.help.footer}
