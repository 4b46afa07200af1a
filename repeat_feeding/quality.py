"""``--quality``: how finely the pre-acquisition candidates are simulated.

Kept apart from :mod:`.simulate` so that the command line can name the qualities without
loading the MPM engine.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass


class Quality(enum.StrEnum):
    """Simulation resolution. A ``StrEnum``: it compares equal to, and is written to JSON as,
    its string ("fast", "full")."""

    FAST = "fast"
    FULL = "full"

    @classmethod
    def _missing_(cls, value: object) -> Quality:
        raise ValueError(f"quality = {value!r}; allowed: {', '.join(q.value for q in cls)}")

    @property
    def settings(self) -> QualitySettings:
        """This quality's :class:`QualitySettings`."""
        return QUALITY[self]


@dataclass(frozen=True)
class QualitySettings:
    """Simulation settings of one :class:`Quality`.

    Attributes:
        dx_m: MPM grid spacing, m.
        particles_per_cell: particles per grid cell Real2Sim samples, or None for each food
            preset's adaptive density.
        max_speedup: at most this many times faster than planned the fork's contact window is
            replayed (>= 1; see :func:`repeat_feeding.simulate.speedup_for`).
        max_speed_m_s: the fork tip's peak speed in a replayed window stays at or below this, m/s.
        max_accel_m_s2: the tip's peak acceleration in contact stays at or below this, m/s^2.
        settle_s: simulated time the food settles after the last contact phase, s.
        cfl: CFL number of the time step (dimensionless; mpm's default is 0.4).
    """

    dx_m: float
    particles_per_cell: float | None
    max_speedup: float
    max_speed_m_s: float
    max_accel_m_s2: float
    settle_s: float
    cfl: float


# "fast" takes CFL 0.5 rather than mpm's 0.4: fewer substeps for outcomes the decision cannot
# tell apart (the measurements are in the README).
QUALITY: dict[Quality, QualitySettings] = {
    Quality.FAST: QualitySettings(dx_m=0.006, particles_per_cell=2.0, max_speedup=8.0, max_speed_m_s=0.6,
                                  max_accel_m_s2=4.9, settle_s=0.05, cfl=0.5),
    Quality.FULL: QualitySettings(dx_m=0.004, particles_per_cell=None, max_speedup=1.0, max_speed_m_s=0.6,
                                  max_accel_m_s2=4.9, settle_s=0.2, cfl=0.4),
}
