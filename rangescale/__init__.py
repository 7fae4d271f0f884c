"""rangescale: range-guided adaptive-scale edge and corner detection.

Olson's method (IEEE TPAMI 22(9), 2000): smooth and detect features at a scale that varies
per pixel with the range to the scene, ``sigma = K / R``, so that features are found at
one size in the world. Range comes from stereo (:func:`stereo_match`), holes are filled by
nearest-neighbour propagation (:func:`fill_holes`), responses come from a small bank of
Gaussian scales interpolated per pixel (:class:`ScaleBank`), gradients are normalised by
sigma, and Canny (:func:`canny`) and Foerstner (:func:`foerstner`) follow. Ordnance of
known size is recognised from the edges and range (:func:`find_ordnance`; all the
recognizer's pieces are in :mod:`rangescale.recognition`).

Pure numpy / scipy / OpenCV / scikit-image; no rendering and no files. Images are
converted with ``skimage.util.img_as_float32`` and filtered in float32. Points are
(x, y) = (column, row) throughout.

Results are the same bits on every x86-64 CPU with AVX2 (see :mod:`rangescale._dispatch`):
importing rangescale before numpy also fixes numpy's CPU dispatch.
"""

# First, before anything imports numpy.
from rangescale import _dispatch  # noqa: F401
from rangescale._validate import SIGMA_MAX, SIGMA_MIN
from rangescale.baselines import (
    baseline_edges,
    difference_of_gaussians,
    gradient_magnitude,
    marr_hildreth,
)
from rangescale.camera import (
    PinholeCamera,
    StereoRig,
    disparity_from_range,
    range_from_disparity,
)
from rangescale.corners import Corners, Foerstner, detect_corners, foerstner
from rangescale.detectors import Detector
from rangescale.edges import EdgeResult, canny, detect_edges
from rangescale.holes import FILL_METHODS, fill_holes, make_holes
from rangescale.lindeberg import lindeberg_scale
from rangescale.recognition import (
    SMALL_BOMB_SIZE,
    Candidates,
    Chains,
    Cues,
    Salience,
    Segments,
    chain_salience,
    extract_segments,
    find_ordnance,
    link_edges,
    merge_collinear,
    merge_duplicates,
)
from rangescale.scale import (
    Gradient,
    ScaleBank,
    ScaleMap,
    gaussian_gradient,
    scale_from_range,
    smooth,
)
from rangescale.stereo import Disparity, StereoMetrics, stereo_match, stereo_metrics

__all__ = [
    "FILL_METHODS",
    "SIGMA_MAX",
    "SIGMA_MIN",
    "SMALL_BOMB_SIZE",
    "Candidates",
    "Chains",
    "Corners",
    "Cues",
    "Detector",
    "Disparity",
    "EdgeResult",
    "Foerstner",
    "Gradient",
    "PinholeCamera",
    "Salience",
    "ScaleBank",
    "ScaleMap",
    "Segments",
    "StereoMetrics",
    "StereoRig",
    "baseline_edges",
    "canny",
    "chain_salience",
    "detect_corners",
    "detect_edges",
    "difference_of_gaussians",
    "disparity_from_range",
    "extract_segments",
    "fill_holes",
    "find_ordnance",
    "foerstner",
    "gaussian_gradient",
    "gradient_magnitude",
    "lindeberg_scale",
    "link_edges",
    "make_holes",
    "marr_hildreth",
    "merge_collinear",
    "merge_duplicates",
    "range_from_disparity",
    "scale_from_range",
    "smooth",
    "stereo_match",
    "stereo_metrics",
]
