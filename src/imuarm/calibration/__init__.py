"""Calibration: the model (model), its file (file), exports, noise and Allan deviation, calibration without an arm.

The package exports the types only: `import imuarm.calibration` loads no YAML; the file's I/O (load, save, dumps,
loads) is imuarm.calibration.file.
"""

from imuarm.calibration.model import (
    FORMAT_VERSION,
    Calibration,
    CalibrationFileError,
    MagCal,
    NoiseModel,
    SensorCal,
    nominal_counts_to_si,
)

__all__ = [
    "FORMAT_VERSION",
    "Calibration",
    "CalibrationFileError",
    "MagCal",
    "NoiseModel",
    "SensorCal",
    "nominal_counts_to_si",
]
