"""The plant: a compliant-contact simulator on pinocchio with sensors, friction and mismatch.

See DESIGN §9. Public API::

    Plant, PlantState, JointReading, ContactForce           (protocol)
    Plane, Box                                              (surfaces)
    Sphere, Capsule                                         (robot contact geometry)
    WristForceSensor, EnvironmentForceSensor, ForceChannel, ForceNoise, PiecewiseVariance,
    JointEncoders                                           (sensors)
    FaultSchedule, SurfaceMoved, SurfaceRemoved, SensorDropout, SensorSpike, SensorStuck
                                                            (injected faults)
    Actuation                                               (torque limits, joint friction)
    PinocchioPlant, scale_masses                            (the simulator)
    CapsulePlaneEstimator, SpherePlaneEstimator, ContactEstimate   (contact-point estimation)
"""

from wbc.plant.actuation import Actuation
from wbc.plant.estimation import CapsulePlaneEstimator, ContactEstimate, SpherePlaneEstimator
from wbc.plant.faults import (
    FaultSchedule,
    SensorDropout,
    SensorSpike,
    SensorStuck,
    SurfaceMoved,
    SurfaceRemoved,
)
from wbc.plant.geometry import Capsule, Sphere, expand_robot_info, from_robot_info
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
    "CapsulePlaneEstimator",
    "ContactEstimate",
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
    "SpherePlaneEstimator",
    "SurfaceMoved",
    "SurfaceRemoved",
    "WristForceSensor",
    "expand_robot_info",
    "from_robot_info",
    "scale_masses",
]
