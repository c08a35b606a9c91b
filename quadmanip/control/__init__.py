"""Controllers: saturation, attitude law (eq. 20), position laws, flight controller, arm servo,
the paper's controller on the Controller interface (:class:`PaperController`), and the gain
certifier (Theorem 3.2 and the position chains)."""

from .arm_servo import ArmServo, ArmServoGains, ArmServoOutput, ArmServoState
from .attitude import AttitudeGains, AttitudeOutput, attitude_torque
from .certifier import CertificateRow, GainCertificate, certify_gains
from .flight import (
    FlightCommand,
    FlightController,
    FlightReference,
    FlightState,
    Measurement,
    SaturationFlags,
    measure,
)
from .paper import PAPER_LOG_SIGNALS, PaperController, PaperControllerState
from .position import (
    POSITION_FORMS,
    AxisGains,
    PositionGains,
    PositionOutput,
    ThrustAttitude,
    desired_attitude_and_thrust,
    integral_for_acceleration,
    position_acceleration,
)
from .saturation import Saturated, saturate, unit_saturation

__all__ = [
    "ArmServo",
    "ArmServoGains",
    "ArmServoOutput",
    "ArmServoState",
    "AttitudeGains",
    "AttitudeOutput",
    "attitude_torque",
    "CertificateRow",
    "GainCertificate",
    "certify_gains",
    "FlightCommand",
    "FlightController",
    "FlightReference",
    "FlightState",
    "Measurement",
    "SaturationFlags",
    "measure",
    "PAPER_LOG_SIGNALS",
    "PaperController",
    "PaperControllerState",
    "POSITION_FORMS",
    "AxisGains",
    "PositionGains",
    "PositionOutput",
    "ThrustAttitude",
    "desired_attitude_and_thrust",
    "integral_for_acceleration",
    "position_acceleration",
    "Saturated",
    "saturate",
    "unit_saturation",
]
