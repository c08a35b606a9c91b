"""quadmanip: a quadrotor carrying a 3-joint arm, modelled with Pinocchio.

Layout of the package (one concept per module):

* :mod:`quadmanip.quaternion`: quaternion conventions (scalar first) and utilities;
* :mod:`quadmanip.params`: frozen physical parameters (SI units);
* :mod:`quadmanip.urdf`: the URDF generator (yourdfpy) and shipped file;
* :mod:`quadmanip.model`: Pinocchio model, state layout, CoM quantities, Γarm;
* :mod:`quadmanip.rotors`: rotor layout, mixer, allocation, drag, gyroscopic torque, motor lag;
* :mod:`quadmanip.plant`: forward dynamics (ABA) and the Lie-group integrators;
* :mod:`quadmanip.mujoco_plant`: the same URDF in MuJoCo, for cross-checks;
* :mod:`quadmanip.control`: saturation, attitude law (eq. 20), position chains (eqs. 38-44),
  flight controller, arm servo, gain certifier (Theorem 3.2);
* :mod:`quadmanip.estimation`: load-mass estimators;
* :mod:`quadmanip.interfaces`: the Protocols of the loop (controller, plant, sensors, load
  estimator, event) and the data passed between them;
* :mod:`quadmanip.sensors`, :mod:`quadmanip.events`: sensors; pushes, gusts, rotor faults, load
  changes and noise as event objects;
* :mod:`quadmanip.closed_loop`: controller → allocation/motors → world step, each replaceable;
* :mod:`quadmanip.recorder`: the preallocated recorder of a run;
* :mod:`quadmanip.scenario`: scenarios as data (TOML), built-in ``paper`` and fault cases;
* :mod:`quadmanip.simulation`: the runner, returning a :class:`SimulationResult`;
* :mod:`quadmanip.results`, :mod:`quadmanip.targets`, :mod:`quadmanip.outputs`: results, metrics,
  the paper's targets, run files;
* :mod:`quadmanip.plotting`, :mod:`quadmanip.visualization`: Fig. 3 / Fig. 4, Meshcat;
* :mod:`quadmanip.cli`: ``quadmanip run`` and ``quadmanip check-gains``.
"""

from .closed_loop import ClosedLoop, LoopReference, StepLog
from .control import AttitudeGains, PaperController, PositionGains
from .control.arm_servo import ArmServo, ArmServoGains
from .control.flight import FlightController
from .errors import (
    IntegrationError,
    ModelError,
    OutputError,
    ParameterError,
    QuadmanipError,
    ScenarioError,
    StateError,
)
from .events import LoadChange, Push, RotorFault, SensorNoise
from .interfaces import Command, Controller, Measurement, Reference
from .model import QuadManipModel, StateLayout
from .params import GRAVITY, ArmParams, BodyParams, LoadParams, RotorParams, VehicleParams
from .plant import ExternalForce, Plant, PlantInput
from .results import SimulationResult
from .rotors import Mixer, MixerOutput, MotorLag
from .scenario import Scenario, builtin_scenarios, load_scenario
from .simulation import ControllerConfig, build_closed_loop, simulate, simulate_batch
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
    "ClosedLoop",
    "LoopReference",
    "StepLog",
    "AttitudeGains",
    "PositionGains",
    "ArmServo",
    "ArmServoGains",
    "FlightController",
    "PaperController",
    "Controller",
    "Command",
    "Measurement",
    "Reference",
    "Push",
    "RotorFault",
    "LoadChange",
    "SensorNoise",
    "SimulationResult",
    "Scenario",
    "builtin_scenarios",
    "load_scenario",
    "ControllerConfig",
    "build_closed_loop",
    "simulate",
    "simulate_batch",
    "QuadmanipError",
    "ParameterError",
    "ModelError",
    "StateError",
    "ScenarioError",
    "OutputError",
    "IntegrationError",
]
