"""The simulator: the Sensor Stick's device model and error model (true motion → raw counts) and motion sources
(docs/simulator.md).

The chips' data-sheet facts are not simulation: they live in `imuarm.chips`.
"""

from imuarm.sim.device_model import (
    AccelModel,
    AccTruth,
    ClockModel,
    DeviceModel,
    EnvironmentModel,
    GyroModel,
    GyroTruth,
    MagModel,
    MagTruth,
    MountingModel,
    TemperatureModel,
)
from imuarm.sim.imu_model import FLAG_ACC_SATURATED, FLAG_GYR_SATURATED, FLAG_MAG_OVERFLOW, ImuSimulator, RawCounts
from imuarm.sim.motion import (
    ConstantRateMotion,
    Hold,
    MotionSource,
    MotionState,
    ReplayMotion,
    Rotate,
    ScriptedMotion,
    StaticMotion,
    Translate,
)

__all__ = [
    "FLAG_ACC_SATURATED",
    "FLAG_GYR_SATURATED",
    "FLAG_MAG_OVERFLOW",
    "AccelModel",
    "AccTruth",
    "ClockModel",
    "DeviceModel",
    "EnvironmentModel",
    "GyroModel",
    "GyroTruth",
    "ImuSimulator",
    "MagModel",
    "MagTruth",
    "MountingModel",
    "RawCounts",
    "TemperatureModel",
    "ConstantRateMotion",
    "Hold",
    "MotionSource",
    "MotionState",
    "ReplayMotion",
    "Rotate",
    "ScriptedMotion",
    "StaticMotion",
    "Translate",
]
