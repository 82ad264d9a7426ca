"""Assembling a run: the world, the learner's prior robot, the estimator and the selector.

:func:`start_learning` builds the estimator and selector from their config nodes and starts the
estimator at the prior; the runner (:func:`fresh_state`) and the :class:`~bodyschema.learner.Learner`
both use it. :class:`RunState` is what a run carries from step to step (and checkpoints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from bodyschema import datasets, robots
from bodyschema.alignment import MIN_ALIGN_ROWS, align_prior, check_units, measures_positions, seen_points
from bodyschema.body import kinematics
from bodyschema.config import ConfigError, RunConfig, build_component
from bodyschema.estimators import Estimator
from bodyschema.observations import DatasetWorld, NoiseModel, SimulatedWorld
from bodyschema.selectors import Selector, build_selector

__all__ = ["RunStreams", "RunState", "build_world", "fresh_state", "start_learning"]


@dataclass
class RunStreams:
    """Independent random streams of one run, so that a selector drawing more or fewer
    numbers never changes the initial error, the held-out set or the measurement noise."""

    init: np.random.Generator
    heldout: np.random.Generator
    noise: np.random.Generator
    selector: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> RunStreams:
        return cls(*(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)))


def start_learning(estimator_node: dict, selector_node: dict, robot: robots.Robot, prior_var: np.ndarray,
                   noise: NoiseModel) -> tuple[Estimator, Selector]:  # fmt: skip
    """The estimator and selector of their config nodes (``name`` and keys, as ``conf/estimator/`` and
    ``conf/selector/`` give them), the estimator started at ``robot``'s model with diagonal prior variance
    ``prior_var`` (p,); a one-line error for a selector that needs a covariance the estimator lacks."""
    estimator: Estimator = build_component(estimator_node, "estimator")
    selector: Selector = build_selector(selector_node)
    if selector.needs_covariance and not estimator.has_covariance:
        raise ConfigError(f"selector '{selector_node['name']}' needs a covariance, which estimator "
                          f"'{estimator_node['name']}' does not keep; use estimator=rls or selector=random")  # fmt: skip
    estimator.start(robot.chain, prior_var, noise, robot.sensor, robot.rank_configurations())
    return estimator, selector


def _check_run(estimator: Estimator, selector: Selector, cfg: RunConfig, world) -> None:
    """What a run's config asks of its estimator and selector beyond :func:`start_learning`'s checks."""
    if cfg.noise.measurement_var_m2 == "auto" and not estimator.estimates_noise:
        raise ConfigError(f"noise.measurement_var_m2=auto needs an estimator that estimates the noise "
                          f"(estimator=robust); estimator '{cfg.estimator['name']}' needs a variance in m²")  # fmt: skip
    if cfg.noise.measurement_var_m2 == "auto" and cfg.world.name == "sim" and cfg.noise.sensor_var_m2 is None:
        raise ConfigError("noise.measurement_var_m2=auto in simulation needs noise.sensor_var_m2 (the simulated sensor)")
    if cfg.max_robot_time_s is not None and world.finite:
        raise ConfigError(f"max_robot_time_s={cfg.max_robot_time_s} stops a run by its robot clock, which a recorded data "
                          "set (world=dataset) does not keep: use steps")  # fmt: skip
    if world.finite and selector.batch_size > 1:
        raise ConfigError(f"selector.batch_size={selector.batch_size} plans configurations in the joint box; the rows of "
                          "a recorded data set (world=dataset) are chosen one at a time: selector.batch_size=1")  # fmt: skip
    if world.finite and not selector.can_choose:
        raise ConfigError(
            f"selector '{cfg.selector['name']}' searches the continuous joint box and cannot choose among the "
            "rows of a recorded data set; use selector=pool or selector=random with world=dataset"
        )


def check_camera_sees_something(robot: robots.Robot, name: str) -> None:
    """A camera that sees none of 2,000 configurations (seeded, not the run's streams) is a config error."""
    if not robot.view_limited:
        return
    sample = robot.sample(np.random.default_rng(0), 2000)
    if not robot.sees(robot.chain, sample).any():
        raise ConfigError(f"camera '{name}' sees the marker in none of 2000 sampled configurations of robot "
                          f"'{robot.name}'; check camera.position, camera.direction and camera.half_angle_deg, or "
                          "the camera sensor's sensor.position_m, sensor.look_at_m and image size")  # fmt: skip


def _turned(rotation: np.ndarray, cfg: RunConfig, rng: np.random.Generator) -> np.ndarray:
    """A marker orientation's initial error: ``rotation`` turned with each rotation-vector component
    uniform in ±√3 sd (``uniform``) or exactly ±sd (``exact``), sd = init.orientation_sd_deg."""
    sd = math.radians(cfg.init.orientation_sd_deg)
    turn = (rng.uniform(-1.0, 1.0, 3) * math.sqrt(3.0) if cfg.init.mode == "uniform" else rng.choice([-1.0, 1.0], 3)) * sd
    return kinematics.matrix_to_rotvec(kinematics.rotvec_to_matrix(turn) @ kinematics.rotvec_to_matrix(rotation))


def _perturb_orientation(chain, cfg: RunConfig, rng: np.random.Generator):
    """The chain's marker orientation with its initial error (:func:`_turned`)."""
    return chain.with_marker_rotation(_turned(chain.marker_rotation, cfg, rng))


def rendered_world(cfg: RunConfig, truth, noise, streams: RunStreams, heldout):
    """``world=pybullet``: the truth (in camera 1's frame) in PyBullet, seen in rendered images."""
    from bodyschema.rendered import RenderedWorld, Scene
    from bodyschema.vision.markers import MarkerSpec

    if truth.is_tree:
        raise ConfigError(f"world=pybullet renders serial chains; robot '{cfg.robot.name}' is a tree (use world=sim)")
    settings = cfg.world.pybullet
    R = cfg.sensor.frame[0]  # the robot base's −z is down; the scene is in camera 1's frame
    scene = Scene(truth, tuple(truth.sensor.cameras), MarkerSpec(settings.marker_dictionary, settings.marker_id),
                  settings.marker_side_m, R @ np.array([0.0, 0.0, -settings.gravity_m_s2]),
                  settings.stiffness_nm_per_rad)  # fmt: skip
    return RenderedWorld(truth, scene, streams.noise, noise, heldout, settings.images_dir)


def build_world(cfg: RunConfig, noise, streams: RunStreams):
    """(world, the robot the learner starts from) for the run's world config."""
    camera = cfg.camera.build()
    if cfg.world.name in ("sim", "pybullet"):
        truth = cfg.world.compliance.apply(cfg.sensor.place(cfg.robot.load()), cfg.seed).with_camera(camera)
        truth = cfg.head.attach(truth.with_sensor(cfg.sensor.build(truth.chain, truth)))
        check_camera_sees_something(truth, cfg.camera.name if camera else cfg.sensor.name)
        prior_chain = cfg.init.perturb(truth.chain, streams.init)
        if truth.chain.oriented and not truth.is_tree:  # drawn after the chain's error, so no other draw moves
            prior_chain = _perturb_orientation(prior_chain.with_marker_rotation(truth.chain.marker_rotation), cfg,
                                               streams.init)  # fmt: skip
        elif truth.chain.oriented:  # a tree: each marker's orientation, in marker order
            prior_chain = prior_chain._replace(markers=tuple(
                replace(m, rotation=_turned(m.rotation, cfg, streams.init)) for m in prior_chain.markers))
        if truth.is_tree and truth.chain.compliance is not None:  # the guess knows nothing of how the truth bends
            prior_chain = prior_chain._replace(compliance=None)
        learner = cfg.compliance.attach(truth.with_chain(prior_chain), truth)  # names, limits, camera, a guess
        if learner.is_tree and not truth.is_tree:  # a chain learned as a bending tree: judged as the same tree
            truth = robots.as_body(truth)
        heldout = truth.sample(streams.heldout, cfg.n_heldout)
        world = (rendered_world(cfg, truth, noise, streams, heldout) if cfg.world.name == "pybullet" else
                 SimulatedWorld(truth, noise, streams.noise, heldout))  # fmt: skip
        return world, learner.with_sensor(truth.sensor.calibrated(learner.chain, learner.home))
    prior = cfg.sensor.place(cfg.robot.load()).with_camera(camera)
    prior = prior.with_sensor(cfg.sensor.build(None, prior))
    if cfg.head.name != "free":
        raise ConfigError("head=servo moves the robot's head before each observation: simulation only (a recorded "
                          "data set holds the head angles its robot reached)")  # fmt: skip
    data = datasets.read_dataset(cfg.world.path, prior.n_joints, cfg.world.skip_bad_rows, prior.joint_names,
                                 prior.sensor, cfg.world.units, named=prior.is_tree)  # fmt: skip
    train, heldout = data.split(cfg.world.test_fraction, streams.heldout)
    if cfg.steps != "all" and cfg.steps > len(train):
        raise ConfigError(f"steps={cfg.steps} exceeds the {len(train)} training rows of {cfg.world.path} "
                          f"(test_fraction {cfg.world.test_fraction})")  # fmt: skip
    alignment = None
    if measures_positions(prior.sensor, prior.is_tree):  # the tracker's frame, before learning (docs/howto.md)
        positions = train.y if prior.is_tree else train.y[:, :3]  # a tree's: (m, K·3), NaN where not seen
        predicted, measured = prior.chain.forward(train.theta), positions
        if prior.is_tree:  # every marker seen, as one point set
            predicted, measured = seen_points(predicted, positions)
        check_units(predicted, measured, str(cfg.world.path), cfg.world.units)
        if len(train) >= MIN_ALIGN_ROWS:
            alignment = align_prior(prior.chain, train.theta, positions, cfg.world.align_mode)
            if alignment.applied:  # the model and the links' masses into the tracker's frame
                R, t = alignment.rotation, alignment.translation
                prior = replace(prior.with_chain(alignment.apply(prior.chain)),
                                masses=tuple(replace(m, position=tuple(R @ m.position + t)) for m in prior.masses))
    prior = cfg.compliance.attach(prior)  # after the alignment: gravity is −z of the measurement frame
    prior = prior.with_sensor(prior.sensor.calibrated(prior.chain, prior.home))
    check_camera_sees_something(prior, cfg.camera.name if camera else cfg.sensor.name)
    return DatasetWorld(train, heldout, prior.sensor, alignment), prior


@dataclass
class RunState:
    """Everything a run carries from one step to the next: pickled into ``checkpoint.pkl`` every
    ``checkpoint_every`` steps, with the byte length of each CSV log at that moment, so that a
    resumed run continues exactly (the same bytes as an uninterrupted one)."""

    world: object
    learner_robot: robots.Robot
    estimator: Estimator
    selector: Selector
    streams: RunStreams
    prior_var: np.ndarray
    n_steps: int
    step: int = 0
    history: list = field(default_factory=list)
    observed: list = field(default_factory=list)
    observed_y: list = field(default_factory=list)
    n_hidden: int = 0  # proposals the camera did not see: steps without an observation
    planned: list = field(default_factory=list)  # the rest of the selector's current batch, observed next
    at: np.ndarray | None = None  # the configuration the robot is at (None: its home, before the first move)
    robot_time_s: float = 0.0  # the simulated clock: every move, settle and measurement so far
    comparison: dict = field(default_factory=dict)
    log_sizes: dict = field(default_factory=dict)


def fresh_state(cfg: RunConfig, noise: NoiseModel) -> RunState:
    """A run's state before its first step: the world, the learner's prior robot, the started estimator
    and the selector."""
    streams = RunStreams.from_seed(cfg.seed)
    world, learner_robot = build_world(cfg, noise, streams)
    prior_var = cfg.compliance.prior_variance(learner_robot, cfg.init.prior_variance_for(learner_robot.chain))
    estimator, selector = start_learning(cfg.estimator, cfg.selector, learner_robot, prior_var, noise)
    _check_run(estimator, selector, cfg, world)
    n_steps = len(world.train) if cfg.steps == "all" else cfg.steps  # "all": every training row, once
    return RunState(world, learner_robot, estimator, selector, streams, prior_var, n_steps)
