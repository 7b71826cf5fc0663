"""poro-model: railway track on a poroviscoelastic (Biot) layered ground under moving loads.

Conventions (see README): SI units; x along the track, y across, z downward; vertical
displacements and loads positive downward; time factor exp(i omega t); Fourier pair
g(x, y) = int int g^(kx, ky) exp(i kx x + i ky y) dkx dky.
"""

__version__ = "0.2.0"
