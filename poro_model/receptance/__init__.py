"""Receptance tables T(kx, Omega) of a track on a ground, and what is built from them:
moving-frame receptances and the zero-order-hold kernels of the FMU."""

from .kernels import moving_receptance, observer_kernels, zoh_kernels
from .table import Envelope, ReceptanceTable, TableFormatError

__all__ = ["Envelope", "ReceptanceTable", "TableFormatError", "moving_receptance", "zoh_kernels",
           "observer_kernels"]
