"""Isotropic elastic material."""

from dataclasses import dataclass
import math
import numbers

from ..errors import PhysicsError

__all__ = ["Material", "MILD_STEEL"]


@dataclass(frozen=True)
class Material:
    """Isotropic elastic material in SI units.

    Parameters
    ----------
    density : float
        Mass density [kg/m^3].
    longitudinal_velocity : float
        Bulk longitudinal velocity cL [m/s].
    shear_velocity : float
        Bulk shear velocity cT [m/s]; the only velocity SH modes depend on.
    name : str
        Label for reports.
    """

    density: float
    longitudinal_velocity: float
    shear_velocity: float
    name: str = "custom"

    def __post_init__(self):
        for field in ("density", "longitudinal_velocity", "shear_velocity"):
            v = getattr(self, field)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and v > 0):
                raise PhysicsError(f"material.{field}={v!r} must be a positive finite number")
            object.__setattr__(self, field, float(v))
        if self.shear_velocity >= self.longitudinal_velocity / math.sqrt(2):
            raise PhysicsError(
                f"material.shear_velocity={self.shear_velocity} must be below "
                f"longitudinal_velocity/sqrt(2)={self.longitudinal_velocity / math.sqrt(2):.0f} m/s "
                "(Poisson's ratio must be positive)"
            )

    @property
    def shear_modulus(self) -> float:
        """mu = rho cT^2 [Pa]."""
        return self.density * self.shear_velocity**2


#: Mild carbon steel of the reference work (its Table I).
MILD_STEEL = Material(7900.0, 5900.0, 3200.0, name="mild_steel")
