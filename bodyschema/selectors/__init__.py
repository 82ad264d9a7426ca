"""Selectors choose the next configuration to observe, sharing one interface::

    theta = selector.propose(estimator, robot, rng)   # (n,) radians, within robot limits

A new selector is one module here plus one file in ``conf/selector/`` whose
``_target_`` names its class.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from bodyschema.estimators import Estimator
from bodyschema.robots import Robot

__all__ = ["Selector"]


class Selector(ABC):
    #: whether the selector needs the estimator's covariance
    needs_covariance: bool = False

    @abstractmethod
    def propose(self, estimator: Estimator, robot: Robot, rng: np.random.Generator) -> np.ndarray:
        """Next configuration (n,) radians within ``robot.lower``/``robot.upper``."""
