"""Layered ground: layers (top first) over a base (half-space or rigid)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

from .materials import BiotMedium, ElasticMedium, Medium, ParameterError, _check

__all__ = ["Layer", "Rigid", "Ground", "Base"]


@dataclass(frozen=True)
class Rigid:
    """Rigid base: u = 0 and w_z = 0 at the bottom of the last layer."""

    model = "rigid"


Base = Union[ElasticMedium, BiotMedium, Rigid]


@dataclass(frozen=True)
class Layer:
    """A homogeneous layer.

    Parameters
    ----------
    medium : ElasticMedium or BiotMedium
    thickness : float
        Thickness [m], > 0.
    """

    medium: Medium
    thickness: float

    def __post_init__(self) -> None:
        if not isinstance(self.medium, (ElasticMedium, BiotMedium)):
            raise ParameterError(f"layer medium must be ElasticMedium or BiotMedium, got {type(self.medium).__name__}")
        _check("thickness", self.thickness, 0.0, None, lo_open=True)


@dataclass(frozen=True)
class Ground:
    """Layers (top first) over a base.

    Parameters
    ----------
    layers : tuple of Layer
        Zero or more layers, top first.
    base : ElasticMedium, BiotMedium or Rigid
        Half-space under the layers, or a rigid base.
    """

    layers: tuple
    base: Base

    def __post_init__(self) -> None:
        object.__setattr__(self, "layers", tuple(self.layers))
        for i, lay in enumerate(self.layers):
            if not isinstance(lay, Layer):
                raise ParameterError(f"layers[{i}] must be a Layer")
        if not isinstance(self.base, (ElasticMedium, BiotMedium, Rigid)):
            raise ParameterError("base must be ElasticMedium, BiotMedium or Rigid")

    @property
    def media(self) -> tuple:
        """Media top first, then the base (a Rigid base is included)."""
        return tuple(l.medium for l in self.layers) + (self.base,)

    @property
    def depth(self) -> float:
        """Total thickness of the layers [m]."""
        return float(sum(l.thickness for l in self.layers))

    def top_medium(self) -> Medium:
        return self.layers[0].medium if self.layers else self.base
