"""The layered ground: media (Biot, elastic), layers and base, exact stiffness matrices,
the surface flexibility G(kr, Omega), body and surface waves.

Imports nothing of the package outside this folder.
"""
