"""Attribute functions A_k : PointCloud -> X_k and their registry (Hjelm et al. 2014, sec. III-A, IV-A)."""

from gxprob.attributes.registry import (
    Attribute,
    defaults,
    euclidean,
    get,
    names,
    register,
    registered,
)

__all__ = ["Attribute", "defaults", "euclidean", "get", "names", "register", "registered"]
