"""Shipped knowledge packs (installed inside the wheel as ``gxprob._kb``).

Each sub-folder is a pack: a ``pack.yaml`` describing objects, tasks and demonstrations, and the
arrays (``.npz``, loaded with ``allow_pickle=False``) of the object views.
"""
