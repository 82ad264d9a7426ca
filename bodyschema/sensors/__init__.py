"""What the sensor measures of the markers, and the measurement model the learners invert (docs/sensors.md).

A sensor turns the body model's prediction into the quantity it measures, with its Jacobian in the
model's parameters (the kinematic Jacobian composed with the sensor's own, analytic), its noise, the
rule of what it can see, and the columns of a recorded data set. One module per sensor:

- :mod:`~bodyschema.sensors.base` — the interface (:class:`Sensor`), several markers per observation
  (a marker not seen is NaN, never zero), the identifiable rank, and a known distance.
- :mod:`~bodyschema.sensors.point` — :class:`PointSensor` (``sensor=point``): each marker's position (3,),
  metres, isotropic noise ``noise.measurement_var_m2`` (the paper's setting, and the default).
- :mod:`~bodyschema.sensors.camera` — :class:`CameraSensor` (``sensor=pixel`` or ``stereo``): pinhole
  projections (u, v), pixels, of one or two cameras, fixed or mounted on the body (a head camera).
- :mod:`~bodyschema.sensors.pose` — :class:`PoseSensor` (``sensor=pose``): position and orientation.
"""

from bodyschema.sensors.base import KnownDistance, Sensor
from bodyschema.sensors.camera import CameraSensor, Pinhole, look_at
from bodyschema.sensors.point import POINT, PointSensor
from bodyschema.sensors.pose import QUATERNION_TOLERANCE, PoseSensor, quaternion_to_rotvec, rotvec_to_quaternion

__all__ = ["Sensor", "PointSensor", "Pinhole", "CameraSensor", "PoseSensor", "KnownDistance", "POINT", "look_at",
           "QUATERNION_TOLERANCE", "quaternion_to_rotvec", "rotvec_to_quaternion"]
