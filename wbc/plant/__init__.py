"""The plant: a compliant-contact simulator on pinocchio with sensors, friction and mismatch.

See docs/design.md §9. Public API::

    Plant, PlantState, JointReading, ContactForce           (protocol)
    Plane, Box                                              (surfaces)
    Sphere, Capsule                                         (robot contact geometry, wbc.geometry)
    WristForceSensor, EnvironmentForceSensor, ForceChannel, ForceNoise, PiecewiseVariance,
    JointEncoders                                           (sensors)
    FaultSchedule, SurfaceMoved, SurfaceRemoved, SensorDropout, SensorSpike, SensorStuck
                                                            (injected faults)
    Actuation                                               (torque limits, joint friction)
    PinocchioPlant, scale_masses                            (the simulator)
"""

from wbc.geometry import Capsule, Sphere, expand_robot_info, from_robot_info
from wbc.plant.actuation import Actuation
from wbc.plant.faults import (
    FaultSchedule,
    SensorDropout,
    SensorSpike,
    SensorStuck,
    SurfaceMoved,
    SurfaceRemoved,
)
from wbc.plant.protocol import ContactForce, JointReading, Plant, PlantState
from wbc.plant.sensors import (
    EnvironmentForceSensor,
    ForceChannel,
    ForceNoise,
    JointEncoders,
    PiecewiseVariance,
    WristForceSensor,
)
from wbc.plant.simulator import PinocchioPlant, scale_masses
from wbc.plant.surfaces import Box, Plane

__all__ = [
    "Actuation",
    "Box",
    "Capsule",
    "ContactForce",
    "EnvironmentForceSensor",
    "FaultSchedule",
    "ForceChannel",
    "ForceNoise",
    "JointEncoders",
    "JointReading",
    "PiecewiseVariance",
    "PinocchioPlant",
    "Plane",
    "Plant",
    "PlantState",
    "SensorDropout",
    "SensorSpike",
    "SensorStuck",
    "Sphere",
    "SurfaceMoved",
    "SurfaceRemoved",
    "WristForceSensor",
    "expand_robot_info",
    "from_robot_info",
    "scale_masses",
]
