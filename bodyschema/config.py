"""Typed configuration of one learning run, validated from Hydra's composed config.

Hydra composes ``conf/`` into a DictConfig; :meth:`RunConfig.from_dictconfig`
turns it into these dataclasses (types checked by OmegaConf, ranges checked
here) so that no code below the runner reads raw dictionaries. Estimator and
selector nodes stay open (``_target_`` plus their own hyperparameters) and
are built by :func:`build_component`.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Any, Optional

import hydra.utils
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bodyschema import robots
from bodyschema.camera import Camera
from bodyschema.observations import NoiseModel

__all__ = ["ConfigError", "RobotConfig", "NoiseConfig", "InitConfig", "CameraConfig", "RunConfig", "build_component"]


class ConfigError(ValueError):
    """A configuration value is wrong; the message names the key and the allowed values."""


@dataclass
class RobotConfig:
    """``name``: a built-in robot, or ``file`` with ``path`` to a YAML robot file."""

    name: str = "baltazar"
    path: Optional[str] = None

    def load(self) -> robots.Robot:
        if self.name == "file":
            if not self.path:
                raise ConfigError("robot.path must name a YAML robot file when robot=file")
            return robots.from_yaml(self.path)
        if self.name not in robots.BUILTIN:
            raise ConfigError(
                f"robot.name '{self.name}' is not a built-in robot; choose one of "
                f"{', '.join(sorted(robots.BUILTIN))} or robot=file robot.path=..."
            )
        return robots.load(self.name)


@dataclass
class NoiseConfig:
    """Measurement noise σ_R² (m² per axis), stabilising state noise σ_Q², simulated sensor noise."""

    name: str = "sim"
    measurement_var_m2: float = 1e-4
    state_noise_var: float = 0.0
    sensor_var_m2: Optional[float] = None

    def model(self) -> NoiseModel:
        try:
            return NoiseModel(self.measurement_var_m2, self.state_noise_var, self.sensor_var_m2)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


@dataclass
class InitConfig:
    """Initial error of the learner's prior: ``mode`` uniform|exact, tilt angle, offset length."""

    name: str = "sim"
    mode: str = "uniform"
    angle_deg: float = 30.0
    length_m: float = 0.15

    @property
    def angle_rad(self) -> float:
        return math.radians(self.angle_deg)


@dataclass
class CameraConfig:
    """Optional field-of-view cone; ``enabled: false`` sees everything."""

    name: str = "none"
    enabled: bool = False
    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    direction: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    half_angle_deg: float = 90.0
    near_m: float = 0.0
    far_m: float = math.inf

    def build(self) -> Camera | None:
        if not self.enabled:
            return None
        try:
            return Camera(self.position, self.direction, self.half_angle_deg, self.near_m, self.far_m)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


@dataclass
class ConvergedConfig:
    """Thresholds of the converged-at metric (SPEC §6)."""

    orient_err_deg: float = 2.0
    loc_err_m: float = 0.01
    pred_err_m: float = 0.01


@dataclass
class RunConfig:
    """One learning run: robot, noise, initial error, estimator, selector, length and seed."""

    seed: int = 0
    steps: int = 200
    eval_every: int = 10
    n_heldout: int = 500
    robot: RobotConfig = field(default_factory=RobotConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    init: InitConfig = field(default_factory=InitConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    converged: ConvergedConfig = field(default_factory=ConvergedConfig)
    estimator: Any = None
    selector: Any = None
    resume: bool = True  # run control, not part of the experiment: excluded from config_digest
    progress: bool = True

    def config_digest(self) -> str:
        """SHA-256 of everything that determines the results (not resume/progress)."""
        doc = OmegaConf.to_yaml(OmegaConf.structured(self))
        doc = "\n".join(line for line in doc.splitlines() if not line.startswith(("resume:", "progress:")))
        return hashlib.sha256(doc.encode()).hexdigest()

    def __post_init__(self) -> None:
        for key in ("steps", "eval_every", "n_heldout"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"{key} must be a positive integer, got {getattr(self, key)}")
        if self.seed < 0:
            raise ConfigError(f"seed must be a non-negative integer, got {self.seed}")
        if self.init.mode not in robots.PERTURB_MODES:
            raise ConfigError(f"init.mode '{self.init.mode}' is not one of {', '.join(robots.PERTURB_MODES)}")
        if self.init.angle_deg < 0 or self.init.length_m < 0:
            raise ConfigError(
                f"init.angle_deg and init.length_m must be >= 0, got {self.init.angle_deg}, {self.init.length_m}"
            )
        for key in ("estimator", "selector"):
            node = getattr(self, key)
            if not isinstance(node, dict) or "_target_" not in node or "name" not in node:
                raise ConfigError(f"{key} must be a config node with 'name' and '_target_'")
        for key in ("orient_err_deg", "loc_err_m", "pred_err_m"):
            if not getattr(self.converged, key) > 0:
                raise ConfigError(f"converged.{key} must be > 0, got {getattr(self.converged, key)}")
        self.noise.model()  # validates the variances
        self.camera.build()

    @classmethod
    def from_dictconfig(cls, cfg: DictConfig) -> "RunConfig":
        """Validate a composed config; extra top-level keys (hydra, experiment) are ignored."""
        keys = {f for f in cls.__dataclass_fields__}
        plain = {k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if k in keys}
        try:
            typed = OmegaConf.merge(OmegaConf.structured(cls), plain)
            return OmegaConf.to_object(typed)
        except OmegaConfBaseException as exc:
            msg = str(exc).splitlines()[0]
            key = getattr(exc, "full_key", None)
            raise ConfigError(f"{key}: {msg}" if key else msg) from None


def build_component(node: dict, kind: str, **kwargs):
    """Instantiate an estimator or selector node (its ``_target_`` class, minus ``name``)."""
    params = {k: v for k, v in node.items() if k != "name"}
    try:
        return hydra.utils.instantiate(params, **kwargs)
    except Exception as exc:  # Hydra wraps import and argument errors alike
        cause = exc.__cause__ or exc
        raise ConfigError(f"{kind} '{node.get('name')}': cannot build {node['_target_']}: {cause}") from None
