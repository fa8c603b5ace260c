"""Pyro distributions: surface-point kernels, surface densities, the axis mixture on [0, 1]."""

from gxprob.distributions.axis_mixture import TruncatedNormalMixture

__all__ = ["TruncatedNormalMixture"]
