"""Decomposition of objects by graspability (the graspability paper): contact pairs, grasp ellipses, robustness,
regions and the gripper pose.

The package, a module a concept:

- the pipeline: :mod:`.decompose` (:func:`decompose` composes the stages, a function each) and its
  result :mod:`.result`;
- the stages, each with its equations: supervoxels (:mod:`gxprob.geometry.supervoxels`) ->
  :mod:`.contact_pairs` (eq. 6-7) -> :mod:`.ellipses` (eq. 8-9, :mod:`.elevation` for
  ``p(phi | g)``, :mod:`.enclosing` for the minimal ellipse), all three in :mod:`.candidates` ->
  :mod:`.reach` (the hand clears the support and the object) -> :mod:`.robustness` (eq. 1-5) and
  :mod:`.features` -> :mod:`.regions` (clusters and overlaps, eq. 10-11; regions and ``p(g | c)``,
  eq. 12-16) -> :mod:`.pose` (eq. 17-21);
- the trained model: :mod:`.model` (:class:`DecompositionModel`, its files, the SVM); the trial
  tags that update its ``p(g | m_i, c)`` posterior (:mod:`gxprob.models.ellipse_robustness`):
  :mod:`.trials`;
- the training campaign and Table 2 in simulation: :mod:`.campaign`, the only part that imports
  :mod:`gxprob.sim` (not imported by this package).

Ellipse feature vectors follow the layout of :data:`FEATURE_NAMES`.
"""

from gxprob.decomposition.candidates import Candidates, candidate_ellipses
from gxprob.decomposition.contact_pairs import (
    ALPHA,
    DEFAULT_T_COLLI,
    DEFAULT_T_THETA,
    ContactPairs,
    collinearity,
    contact_pairs,
    local_maxima,
    normal_angle,
    pair_score,
)
from gxprob.decomposition.decompose import (
    Decomposition,
    Region,
    decompose,
    decompose_views,
)
from gxprob.decomposition.elevation import UP, ElevationPrior, plane_elevation
from gxprob.decomposition.ellipses import (
    Ellipses,
    fit_ellipses,
    fit_score,
)
from gxprob.decomposition.enclosing import minimal_ellipse
from gxprob.decomposition.features import (
    FEATURE_NAMES,
    GEOMETRY_COLUMNS,
    ROBUSTNESS_COLUMNS,
    ellipse_features,
)
from gxprob.decomposition.pose import (
    GRAVITY,
    grasp_from_ellipse,
    grasp_poses,
    grasp_width,
    paper_axes,
)
from gxprob.decomposition.regions import (
    assign_clusters,
    class_posterior,
    cluster_grasp_probability,
    ellipse_membership,
    merge_regions,
    middle_ellipses,
    overlap_matrix,
    remove_overlaps,
)
from gxprob.decomposition.robustness import (
    DIRECTIONS,
    area_difference,
    direction_probability,
    learn_threshold,
    step_success,
)

__all__ = [
    "ALPHA",
    "DEFAULT_T_COLLI",
    "DEFAULT_T_THETA",
    "DIRECTIONS",
    "FEATURE_NAMES",
    "GEOMETRY_COLUMNS",
    "GRAVITY",
    "ROBUSTNESS_COLUMNS",
    "UP",
    "Candidates",
    "ContactPairs",
    "Decomposition",
    "DecompositionModel",
    "ElevationPrior",
    "Ellipses",
    "Region",
    "area_difference",
    "assign_clusters",
    "candidate_ellipses",
    "class_posterior",
    "cluster_grasp_probability",
    "collinearity",
    "contact_pairs",
    "decompose",
    "decompose_views",
    "direction_probability",
    "ellipse_features",
    "ellipse_membership",
    "fit_ellipses",
    "fit_score",
    "grasp_from_ellipse",
    "grasp_poses",
    "grasp_width",
    "learn_threshold",
    "local_maxima",
    "merge_regions",
    "middle_ellipses",
    "minimal_ellipse",
    "normal_angle",
    "overlap_matrix",
    "pair_score",
    "paper_axes",
    "plane_elevation",
    "remove_overlaps",
    "step_success",
]


def __getattr__(name: str) -> object:
    # the trained model pulls in its robustness posterior (scipy.stats): load it on first use
    if name == "DecompositionModel":
        from gxprob.decomposition.model import DecompositionModel

        return DecompositionModel
    raise AttributeError(f"module 'gxprob.decomposition' has no attribute {name!r}")
