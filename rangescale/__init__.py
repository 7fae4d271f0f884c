"""rangescale: range-guided adaptive-scale edge and corner detection.

Olson's method (IEEE TPAMI 22(9), 2000): smooth and detect features at a scale that varies
per pixel with the range to the scene, ``sigma = K / R``, so that features are found at
one size in the world. Range comes from stereo (:func:`stereo_match`), holes are filled by
nearest-neighbour propagation (:func:`fill_holes`), responses come from a small bank of
Gaussian scales interpolated per pixel (:class:`ScaleBank`), gradients are normalised by
sigma, and Canny (:func:`canny`) and Foerstner (:func:`foerstner`) follow.

Pure numpy / scipy / OpenCV / scikit-image; no rendering and no files. Images are
converted with ``skimage.util.img_as_float32`` and filtered in float32.
"""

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
from rangescale.corners import detect_corners, foerstner
from rangescale.edges import EdgeResult, canny, detect_edges
from rangescale.holes import FILL_METHODS, fill_holes
from rangescale.lindeberg import lindeberg_scale
from rangescale.scale import (
    Gradient,
    ScaleBank,
    ScaleMap,
    gaussian_gradient,
    scale_from_range,
    smooth,
)
from rangescale.stereo import Disparity, stereo_match, stereo_metrics

__all__ = [
    "FILL_METHODS",
    "Disparity",
    "EdgeResult",
    "Gradient",
    "PinholeCamera",
    "ScaleBank",
    "ScaleMap",
    "StereoRig",
    "baseline_edges",
    "canny",
    "detect_corners",
    "detect_edges",
    "difference_of_gaussians",
    "disparity_from_range",
    "fill_holes",
    "foerstner",
    "gaussian_gradient",
    "gradient_magnitude",
    "lindeberg_scale",
    "marr_hildreth",
    "range_from_disparity",
    "scale_from_range",
    "smooth",
    "stereo_match",
    "stereo_metrics",
]
