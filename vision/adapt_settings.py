"""The closed loop's re-planning window ([adapt] in job.toml), apart from the numerics that use it
(vision.adapt): layer-height ratios, how many layers take the error out, the height map's cells, and
how much of a scan must lie on the part."""

from __future__ import annotations

from dataclasses import dataclass

from robot.exceptions import InputError


@dataclass(frozen=True)
class AdaptSettings:
    """The re-planning window ([adapt] in job.toml): commanded layer height between min_ratio and
    max_ratio of nominal, the error taken out over converge_layers layers, height-map cells of
    cell_mm; a scan point counts as on the part when within max_deviation_mm of its planned top,
    and at least min_fitness of the points over the part must be."""

    min_ratio: float = 0.7
    max_ratio: float = 1.3
    converge_layers: int = 1
    cell_mm: float = 5.0
    max_deviation_mm: float = 20.0
    min_fitness: float = 0.5

    def __post_init__(self) -> None:
        if not (0.1 <= self.min_ratio <= 1.0 <= self.max_ratio <= 3.0):
            raise InputError(
                f"[adapt] min_ratio {self.min_ratio} and max_ratio {self.max_ratio}: "
                "expected 0.1 <= min_ratio <= 1 <= max_ratio <= 3"
            )
        if not (isinstance(self.converge_layers, int) and self.converge_layers >= 1):
            raise InputError(f"[adapt] converge_layers = {self.converge_layers!r}: expected a whole number >= 1")
        if not (0.1 <= self.cell_mm <= 1000.0):
            raise InputError(f"[adapt] cell_mm = {self.cell_mm!r}: expected 0.1 .. 1000 mm")
