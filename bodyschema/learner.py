"""The Learner: body-schema learning driven from your own robot loop (ask/tell).

::

    from bodyschema import Learner, robots
    learner = Learner(robots.from_yaml("prior.yaml"), estimator="robust", selector="direct",
                      noise_var_m2=1e-4, seed=0)
    theta = learner.suggest()          # next configuration (n,), within limits (and camera)
    learner.observe(theta, y)          # one measured marker position (3,)
    learner.robot, learner.covariance  # current estimate; learner.predict(theta) -> (3,)
    learner.save("model.yaml")         # Learner.load("model.yaml") continues where it stopped

Estimators and selectors are built from the same config files as ``bodyschema-run``
(``conf/estimator/NAME.yaml``, ``conf/selector/NAME.yaml``), with ``estimator_params`` /
``selector_params`` overriding their values; the random stream is the runner's
selector stream for ``seed``, so the same inputs give the same proposals as a run.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
import yaml
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bodyschema import robots
from bodyschema.alignment import ALIGN_MODES, MIN_ALIGN_ROWS, align_prior, check_units, measures_positions, seen_points
from bodyschema.assembly import RunStreams, start_learning
from bodyschema.config import ConfigError
from bodyschema.datasets import MAX_ABS_POSITION_M, UNITS
from bodyschema.estimators import Estimator
from bodyschema.observations import NoiseModel
from bodyschema.robots import Robot
from bodyschema.selectors import Selector

__all__ = ["Learner", "LIMIT_TOLERANCE_RAD"]

#: How far a measured joint angle may lie beyond its limit (encoder overshoot) before observe refuses it.
LIMIT_TOLERANCE_RAD = 1e-3


def _node(group: str, name: str, params: dict | None, seed: int = 0) -> dict:
    """The config node of ``conf/GROUP/NAME.yaml`` with ``params`` over it (what ``GROUP=NAME`` composes)."""
    files = importlib.resources.files("bodyschema.conf") / group
    path = files / f"{name}.yaml"
    if not path.is_file():
        options = sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".yaml"))
        raise ConfigError(f"{group} '{name}' is unknown; choose one of {', '.join(options)}")
    # a config node may take the run's seed (``seed: ${seed}``); here the Learner's seed is the run's
    node = OmegaConf.merge({"seed": seed}, {"node": OmegaConf.load(str(path))}, {"node": params or {}})
    return OmegaConf.to_container(node, resolve=True)["node"]


class Learner:
    """Parameters
    ----------
    robot : Robot — the prior model (names, limits, camera and a nominal chain)
    estimator, selector : names of ``conf/estimator/`` and ``conf/selector/`` options
    noise_var_m2 : measurement variance per coordinate (m²); state_noise_var : σ_Q²
    prior_var : array (6 n + 3,), optional — prior variances; default from ``init`` (a nominal
        model a few centimetres off: uniform 5°/3 cm)
    seed : int — seeds the selector's random stream
    estimator_params, selector_params : dict — override config values
    align : ``auto`` | ``true`` | ``false`` — after ``align_after_obs`` observations of positions, find
        the tracker's frame from them (:mod:`bodyschema.alignment`) and, where it applies (``auto``: when
        it at least halves their median residual), start again from the prior in that frame with the
        observations so far; ``alignment_`` is what was found
    units : ``m`` | ``mm`` — the unit of the measured positions given to :meth:`observe`
    compliance : ``none`` | ``joint`` | ``lateral`` — what the model learns of the body bending under
        gravity (``conf/compliance/``, docs/compliance.md), ``compliance_params`` overriding its keys; a
        robot whose file already bends keeps its compliance (learned, or known with ``none``)
    """

    def __init__(self, robot: Robot, estimator: str = "robust", selector: str = "direct", noise_var_m2: float = 1e-4,
                 state_noise_var: float = 1e-8, prior_var: np.ndarray | None = None, seed: int = 0,
                 estimator_params: dict | None = None, selector_params: dict | None = None, init: str = "nominal",
                 sensor: str = "point", sensor_params: dict | None = None, align: str = "auto",
                 align_after_obs: int = 10, units: str = "m", compliance: str = "none",
                 compliance_params: dict | None = None):  # fmt: skip
        from bodyschema.config import ComplianceConfig, load_sensor_preset
        from bodyschema.datasets import UNITS

        self.sensor_name, self.sensor_params = sensor, sensor_params
        sensor_cfg = load_sensor_preset(sensor, **(sensor_params or {}))
        robot = sensor_cfg.orient(robot)  # already in the sensor's measurement frame: camera 1 for cameras
        self.compliance_name, self.compliance_params = compliance, compliance_params
        try:
            compliance_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ComplianceConfig),
                                                                 _node("compliance", compliance, compliance_params)))
        except OmegaConfBaseException as exc:
            raise ConfigError(f"compliance_params: {str(exc).splitlines()[0]}") from None
        compliance_cfg.check()
        robot = compliance_cfg.attach(robot)
        robot = robot.with_sensor(sensor_cfg.build(None, robot).calibrated(robot.chain, robot.home))
        self.estimator_name, self.selector_name = estimator, selector
        self.estimator_params, self.selector_params = estimator_params, selector_params
        self.noise = NoiseModel(noise_var_m2, state_noise_var)
        self.seed = seed
        self.init = init
        if prior_var is None:
            from bodyschema.config import InitConfig

            init_node = OmegaConf.load(str(importlib.resources.files("bodyschema.conf") / "init" / f"{init}.yaml"))
            prior_var = compliance_cfg.prior_variance(robot, OmegaConf.to_object(OmegaConf.merge(
                OmegaConf.structured(InitConfig), init_node)).prior_variance_for(robot.chain))  # fmt: skip
        if align not in ALIGN_MODES:
            raise ConfigError(f"align must be one of {', '.join(ALIGN_MODES)}, got {align!r}")
        if units not in UNITS:
            raise ConfigError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
        if isinstance(align_after_obs, bool) or not isinstance(align_after_obs, int) or align_after_obs < MIN_ALIGN_ROWS:
            raise ConfigError(f"align_after_obs must be an integer >= {MIN_ALIGN_ROWS}, got {align_after_obs!r}")
        self.align, self.align_after_obs, self.units = align, align_after_obs, units
        self.prior_robot_ = robot
        self.prior_var_ = np.asarray(prior_var, dtype=float)
        # built and started as a run's are (bodyschema.assembly), from the same config files
        self.estimator_, self.selector_ = start_learning(_node("estimator", estimator, estimator_params, seed),
                                                         _node("selector", selector, selector_params, seed),
                                                         robot, self.prior_var_, self.noise)  # fmt: skip
        self.rng_ = RunStreams.from_seed(seed).selector
        self.n_observations_ = 0
        self.observations_: list[tuple[np.ndarray, np.ndarray]] = []  # what a re-start from the aligned prior replays
        self.alignment_ = None

    @property
    def estimator(self) -> Estimator:
        return self.estimator_

    @property
    def selector(self) -> Selector:
        return self.selector_

    @property
    def robot(self) -> Robot:
        """The prior robot with the current estimate of the chain."""
        return self.prior_robot_.with_chain(self.estimator_.chain)

    @property
    def covariance(self) -> np.ndarray | None:
        return self.estimator_.covariance

    def suggest(self) -> np.ndarray:
        """The next configuration to measure, (n,) radians."""
        return self.selector_.propose(self.estimator_.planning, self.robot, self.rng_)

    def choose(self, candidates: np.ndarray) -> int:
        """Index of the best of ``candidates`` (m, n), e.g. the configurations a planner can reach."""
        return self.selector_.choose(self.estimator_.planning, self.robot, np.asarray(candidates, dtype=float), self.rng_)

    def observe(self, theta: np.ndarray, y: np.ndarray) -> Learner:
        """Learn from one measurement: configuration (n,) radians and the sensor's measurement in its
        recorded columns: (x, y, z) metres, (u, v) or (u1, v1, u2, v2) pixels, (x, y, z, qw, qx, qy, qz)."""
        theta, y = np.asarray(theta, dtype=float), np.asarray(y, dtype=float)
        sensor = self.prior_robot_.sensor
        width = len(sensor.columns)
        if theta.shape != (self.prior_robot_.n_joints,) or y.shape != (width,):
            raise ValueError(f"observe takes theta ({self.prior_robot_.n_joints},) and y ({width},) "
                             f"({', '.join(sensor.columns)}), got {theta.shape} and {y.shape}")  # fmt: skip
        if not np.all(np.isfinite(theta)):
            raise ValueError("observe: theta must be finite")
        self._check_markers(y)
        robot = self.prior_robot_
        outside = np.flatnonzero((theta < robot.lower - LIMIT_TOLERANCE_RAD) | (theta > robot.upper + LIMIT_TOLERANCE_RAD))
        if outside.size:
            j = int(outside[0])
            raise ValueError(f"observe: theta[{j}] = {theta[j]:.6g} rad is outside the limits of joint "
                             f"'{robot.joint_names[j]}' [{robot.lower[j]:.6g}, {robot.upper[j]:.6g}] "
                             "(radians; check the units and the joint order)")  # fmt: skip
        y = self._in_metres(y)
        measured = sensor.parse(y[None, :])[0]
        self.estimator_.update(theta, measured)
        self.n_observations_ += 1
        if measures_positions(self.prior_robot_.sensor, self.prior_robot_.is_tree) and self.align != "false" and self.alignment_ is None:
            self.observations_.append((theta, measured))
            if len(self.observations_) == self.align_after_obs:
                self._align()
        return self

    def _check_markers(self, y: np.ndarray) -> None:
        """Finite, or with several markers NaN for every column of a marker not seen (at least one seen)."""
        sensor = self.prior_robot_.sensor
        if sensor.n_markers == 1 or np.all(np.isfinite(y)):
            if not np.all(np.isfinite(y)):
                raise ValueError("observe: y must be finite")
            return
        blocks = np.isfinite(y).reshape(sensor.n_markers, -1)
        half = np.flatnonzero(blocks.any(axis=1) & ~blocks.all(axis=1))
        if half.size:
            k = int(half[0])
            raise ValueError(f"observe: marker '{sensor.markers[k]}' is partly NaN; a marker not seen is NaN in "
                             "every one of its columns")  # fmt: skip
        if not blocks.any():
            raise ValueError("observe: y sees no marker (every column is NaN)")

    def _in_metres(self, y: np.ndarray) -> np.ndarray:
        """``y`` with its position columns in metres; a position beyond 100 m is another unit."""
        sensor = self.prior_robot_.sensor
        y = y.copy()
        for k, column in enumerate(sensor.columns):
            if column in sensor.position_columns:
                y[k] *= UNITS[self.units]
                if abs(y[k]) > MAX_ABS_POSITION_M:
                    hint = "did you mean millimetres? pass units='mm'" if self.units == "m" else "check the units"
                    raise ValueError(f"observe: {column} = {y[k] / UNITS[self.units]:.6g} {self.units} is beyond "
                                     f"{MAX_ABS_POSITION_M:g} m from the tracker; {hint}")  # fmt: skip
        return y

    def _align(self) -> None:
        """Find the tracker's frame from the observations so far; where it applies, start again from the
        prior in that frame and learn the same observations again."""
        thetas = np.array([t for t, _ in self.observations_])
        prior = self.prior_robot_
        positions = np.array([y if prior.is_tree else y[:3] for _, y in self.observations_])
        predicted, measured = prior.chain.forward(thetas), positions
        if prior.is_tree:  # every marker seen, as one point set
            predicted, measured = seen_points(predicted, positions)
        check_units(predicted, measured, "observe", self.units, "units=")
        found = align_prior(prior.chain, thetas, positions, self.align, seed=self.seed)
        self.alignment_ = found.to_dict()
        if found.applied:
            self.prior_robot_ = prior.with_chain(found.apply(prior.chain))
            self.estimator_.start(self.prior_robot_.chain, self.prior_var_, self.noise, prior.sensor,
                                  self.prior_robot_.rank_configurations())
            for theta, measured in self.observations_:
                self.estimator_.update(theta, measured)
        self.observations_ = []

    def predict(self, theta: np.ndarray) -> np.ndarray:
        return self.estimator_.predict(theta)

    def save(self, path: str | Path) -> None:
        """The learned robot (YAML robot format) plus a ``learner:`` section to continue from."""
        doc = robots.robot_to_dict(self.robot)
        doc["learner"] = {
            "estimator": self.estimator_name, "selector": self.selector_name,
            "estimator_params": self.estimator_params or {}, "selector_params": self.selector_params or {},
            "noise_var_m2": self.noise.measurement_var_m2, "state_noise_var": self.noise.state_noise_var,
            "seed": self.seed, "init": self.init, "n_observations": self.n_observations_,
            "align": self.align, "align_after_obs": self.align_after_obs, "units": self.units,
            "alignment": self.alignment_, "observations": [[t.tolist(), y.tolist()] for t, y in self.observations_],
            "sensor": self.sensor_name, "sensor_params": self.sensor_params or {},
            "compliance": self.compliance_name, "compliance_params": self.compliance_params or {},
            "prior": robots.robot_to_dict(self.prior_robot_),
            "estimator_state": self.estimator_.state(),
            "rng_state": self.rng_.bit_generator.state,
        }  # fmt: skip
        Path(path).write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))

    @classmethod
    def load(cls, path: str | Path) -> Learner:
        """A learner saved with :meth:`save`, ready to continue."""
        path = Path(path)
        doc = yaml.safe_load(path.read_text())
        if not isinstance(doc, dict) or "learner" not in doc:
            raise ValueError(f"{path}: no 'learner' section; it was not written by Learner.save")
        state = doc["learner"]
        prior = robots.robot_from_dict(state["prior"], f"{path} (learner.prior)")
        learner = cls(prior, state["estimator"], state["selector"], state["noise_var_m2"], state["state_noise_var"],
                      seed=state["seed"], estimator_params=state["estimator_params"] or None,
                      selector_params=state["selector_params"] or None, init=state["init"],
                      sensor=state.get("sensor", "point"), sensor_params=state.get("sensor_params") or None,
                      align=state.get("align", "auto"), align_after_obs=state.get("align_after_obs", 10),
                      units=state.get("units", "m"), compliance=state.get("compliance", "none"),
                      compliance_params=state.get("compliance_params") or None)  # fmt: skip
        learner.alignment_ = state.get("alignment")
        learner.observations_ = [(np.array(t), np.array(y)) for t, y in state.get("observations", [])]
        learner.estimator_.restore(state["estimator_state"])
        learner.rng_.bit_generator.state = state["rng_state"]
        learner.n_observations_ = state["n_observations"]
        return learner
