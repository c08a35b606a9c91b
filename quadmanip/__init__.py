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
* :mod:`quadmanip.closed_loop`: a loop of your parts (controller, estimator, sensors, mixer,
  motors, plant), flown on the engine;
* :mod:`quadmanip.scenario`: scenarios as data (TOML), built-in ``paper`` and fault cases;
* :mod:`quadmanip.simulation`: the runner, returning a :class:`SimulationResult`;
* :mod:`quadmanip.results`, :mod:`quadmanip.targets`, :mod:`quadmanip.outputs`: results, metrics,
  the paper's targets, run files;
* :mod:`quadmanip.plotting`, :mod:`quadmanip.visualization`: Fig. 3 / Fig. 4, Meshcat;
* :mod:`quadmanip.cli`: ``quadmanip run`` and ``quadmanip check-gains``.
"""

from typing import TYPE_CHECKING

from ._version import __version__
from .errors import (
    IntegrationError,
    ModelError,
    OutputError,
    ParameterError,
    QuadmanipError,
    ScenarioError,
    StateError,
)

if TYPE_CHECKING:  # what the names are, for type checkers and editors
    from .closed_loop import ClosedLoop
    from .control import AttitudeGains, PaperController, PositionGains
    from .control.arm_servo import ArmServo, ArmServoGains
    from .control.flight import FlightController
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

_LAZY = {
    "ClosedLoop": "closed_loop",
    "AttitudeGains": "control", "PaperController": "control", "PositionGains": "control",
    "ArmServo": "control.arm_servo", "ArmServoGains": "control.arm_servo",
    "FlightController": "control.flight",
    "LoadChange": "events", "Push": "events", "RotorFault": "events", "SensorNoise": "events",
    "Command": "interfaces", "Controller": "interfaces", "Measurement": "interfaces",
    "Reference": "interfaces",
    "QuadManipModel": "model", "StateLayout": "model",
    "GRAVITY": "params", "ArmParams": "params", "BodyParams": "params", "LoadParams": "params",
    "RotorParams": "params", "VehicleParams": "params",
    "ExternalForce": "plant", "Plant": "plant", "PlantInput": "plant",
    "SimulationResult": "results",
    "Mixer": "rotors", "MixerOutput": "rotors", "MotorLag": "rotors",
    "Scenario": "scenario", "builtin_scenarios": "scenario", "load_scenario": "scenario",
    "ControllerConfig": "simulation", "build_closed_loop": "simulation",
    "simulate": "simulation", "simulate_batch": "simulation",
    "build_urdf": "urdf", "default_urdf_path": "urdf", "urdf_string": "urdf",
    "write_urdf": "urdf",
}
"""Where each top-level name lives: ``import quadmanip`` loads none of them (nor numpy or
Pinocchio); the first use of a name imports its module (PEP 562)."""


def __getattr__(name: str):
    import importlib

    module = _LAZY.get(name)
    if module is None:  # a submodule (``quadmanip.quaternion``) is imported on first use too
        if not name.startswith("_"):
            import importlib.util

            if importlib.util.find_spec(f"{__name__}.{name}") is not None:
                return importlib.import_module(f".{name}", __name__)
        raise AttributeError(f"module 'quadmanip' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))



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
