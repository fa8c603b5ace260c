"""Pyro distributions of gxprob: the axis mixture on [0, 1] (task constraints) and the surface-point
kernels on R^3 x S^2 with the surface densities built from them (gripper constraints)."""

from gxprob.distributions.axis_mixture import TruncatedNormalMixture
from gxprob.distributions.kernels import R3Kernel, R3xS2PKernel, S2PKernel
from gxprob.distributions.surface_density import SurfaceDensity

__all__ = ["R3Kernel", "R3xS2PKernel", "S2PKernel", "SurfaceDensity", "TruncatedNormalMixture"]
