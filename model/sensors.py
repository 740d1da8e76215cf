"""Accelerometer datasheets (Sec. 3.2) and the standard gravity the sensors are specified in.

ADXL325 (+-5 g) and ADXL326 (+-16 g) are ratiometric analog sensors: at
3.0 V supply the typical sensitivity is 174 mV/g and 57 mV/g and the zero-g
level is half the supply (1.5 V); both scale with the supply.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["G0", "SENSOR_MODELS", "SensorModel"]

G0 = 9.80665
"""Standard gravity, the g of accelerometer datasheets [m/s^2]."""


@dataclass(frozen=True)
class SensorModel:
    """Typical datasheet values of one accelerometer type, at ``supply_v``."""

    range_g: float
    """Full-scale range [g]."""
    sensitivity_v_per_g: float
    """Sensitivity at ``supply_v`` [V/g] (ratiometric: scales with the supply)."""
    zero_g_v: float
    """Zero-g output at ``supply_v`` [V] (half the supply)."""
    noise_ug_per_rthz: float
    """Noise density [ug/sqrt(Hz)]."""
    supply_v: float = 3.0
    """Supply voltage the typical values are given at [V]."""

    def sensitivity_at(self, supply_v: float) -> float:
        """Ratiometric sensitivity at another supply [V/g]."""
        return self.sensitivity_v_per_g * supply_v / self.supply_v


SENSOR_MODELS = {
    "ADXL325": SensorModel(
        range_g=5.0, sensitivity_v_per_g=0.174, zero_g_v=1.5, noise_ug_per_rthz=250.0
    ),
    "ADXL326": SensorModel(
        range_g=16.0, sensitivity_v_per_g=0.057, zero_g_v=1.5, noise_ug_per_rthz=300.0
    ),
}
"""Datasheet values by model name (Analog Devices ADXL325, ADXL326; typical, 3.0 V)."""
