"""quadmanip: a quadrotor carrying a 3-joint arm, modelled with Pinocchio.

Layout of the package (one concept per module):

* :mod:`quadmanip.quaternion`: quaternion conventions (scalar first) and utilities;
* :mod:`quadmanip.params`: frozen physical parameters (SI units);
* :mod:`quadmanip.urdf`: the URDF generator (yourdfpy) and shipped file;
* :mod:`quadmanip.model`: Pinocchio model, state layout, CoM quantities, Γarm;
* :mod:`quadmanip.rotors`: rotor layout, mixer, allocation, drag, gyroscopic torque, motor lag;
* :mod:`quadmanip.plant`: forward dynamics (ABA) and the Lie-group integrators.
"""

from .errors import (
    IntegrationError,
    ModelError,
    OutputError,
    ParameterError,
    QuadmanipError,
    ScenarioError,
    StateError,
)
from .model import QuadManipModel, StateLayout
from .params import GRAVITY, ArmParams, BodyParams, LoadParams, RotorParams, VehicleParams
from .plant import ExternalForce, Plant, PlantInput
from .rotors import Mixer, MixerOutput, MotorLag
from .urdf import build_urdf, default_urdf_path, urdf_string, write_urdf

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "GRAVITY",
    "ArmParams",
    "BodyParams",
    "LoadParams",
    "RotorParams",
    "VehicleParams",
    "QuadManipModel",
    "StateLayout",
    "Mixer",
    "MixerOutput",
    "MotorLag",
    "ExternalForce",
    "Plant",
    "PlantInput",
    "build_urdf",
    "default_urdf_path",
    "urdf_string",
    "write_urdf",
    "QuadmanipError",
    "ParameterError",
    "ModelError",
    "StateError",
    "ScenarioError",
    "OutputError",
    "IntegrationError",
]
