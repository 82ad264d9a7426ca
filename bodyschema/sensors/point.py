"""The 3-D point sensor (``sensor=point``): each marker's position in the measurement frame, metres,
isotropic noise ``noise.measurement_var_m2`` (the paper's setting, and the default)."""

from __future__ import annotations

import math

import numpy as np

from bodyschema.body.kinematics import Chain, forward_many
from bodyschema.sensors.base import Sensor

__all__ = ["PointSensor", "POINT"]


class PointSensor(Sensor):
    """Each marker's 3-D position in the measurement frame (the model's base frame), metres."""

    name = "point"
    marker_position_columns = ("x", "y", "z")

    def measure_markers(self, model, theta):
        return model.marker_points(theta, want_jac=True)

    def predict_markers(self, model, theta):
        return model.marker_points(theta)

    def predict_params(self, model, params, theta):
        if isinstance(model, Chain):  # one compiled call for every parameter vector
            return forward_many(model, params, theta)
        return super().predict_params(model, params, theta)

    def marker_sd(self, noise):
        return np.full(3, math.sqrt(noise.measurement_var_m2))

    def simulated_sd(self, noise):
        return np.full(self.dim, math.sqrt(noise.simulated_var_m2))


#: the default sensor
POINT = PointSensor()
