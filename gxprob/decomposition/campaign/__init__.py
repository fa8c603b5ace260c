"""The training campaign of the decomposition (the graspability paper, sec. 3 and 5) and its Table 2, in simulation.

The only part of :mod:`gxprob.decomposition` that imports :mod:`gxprob.sim`:
:mod:`~.objects` (training and held-out objects, the camera rig), :mod:`~.training` (the grasp
campaign and the fit of a :class:`~gxprob.decomposition.model.DecompositionModel`) and
:mod:`~.evaluation` (the paper's Table 2 on held-out objects). The names below load on first use.
"""

from __future__ import annotations

from gxprob._lazy import lazy_exports

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "CAMERA_PAIRS": "gxprob.decomposition.campaign.objects",
    "PAPER_TABLE2": "gxprob.decomposition.campaign.evaluation",
    "TEST_YCB": "gxprob.decomposition.campaign.objects",
    "TRAIN_YCB": "gxprob.decomposition.campaign.objects",
    "Table2": "gxprob.decomposition.campaign.evaluation",
    "Table2Row": "gxprob.decomposition.campaign.evaluation",
    "TrainingData": "gxprob.decomposition.campaign.training",
    "camera_azimuths": "gxprob.decomposition.campaign.objects",
    "capture_views": "gxprob.decomposition.campaign.objects",
    "collect": "gxprob.decomposition.campaign.training",
    "fit": "gxprob.decomposition.campaign.training",
    "holdout_objects": "gxprob.decomposition.campaign.evaluation",
    "holdout_primitives": "gxprob.decomposition.campaign.objects",
    "table2": "gxprob.decomposition.campaign.evaluation",
    "train": "gxprob.decomposition.campaign.training",
    "training_objects": "gxprob.decomposition.campaign.objects",
    "youden_threshold": "gxprob.decomposition.campaign.training",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
