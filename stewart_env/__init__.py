"""stewart-gym: a verified Stewart-platform model, simulator and Gymnasium benchmark.

The model follows Omran et al., *Genetic Algorithm Based Optimal Control for a 6-DOF Non
Redundant Stewart Manipulator*, with the conventions of ``docs/model.md``.
"""

from .model import (
    GEOMETRIES,
    HOME_POSE,
    ForwardKinematicsError,
    SingularPoseError,
    StewartModel,
    circle_joints,
)

__version__ = "0.1.0"

__all__ = [
    "GEOMETRIES",
    "HOME_POSE",
    "ForwardKinematicsError",
    "SingularPoseError",
    "StewartModel",
    "circle_joints",
    "__version__",
]
