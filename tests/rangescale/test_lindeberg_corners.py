import numpy as np
import pytest
from scipy import ndimage as ndi

from rangescale import ScaleBank, canny, detect_corners, foerstner, lindeberg_scale


@pytest.mark.parametrize("sigma_blur", [1.3, 1.6, 2.0, 2.5, 2.8])
def test_lindeberg_selects_the_blur_scale(sigma_blur):
    img = np.zeros((64, 96))
    img[:, 48:] = 1.0
    img = ndi.gaussian_filter(img, sigma_blur)
    s = lindeberg_scale(img)
    t0, t = sigma_blur**2, float(s[32, 47]) ** 2
    assert abs(t - t0) <= 0.25 * t0, (t, t0)


def test_lindeberg_map_is_inside_the_bank_and_feeds_canny(camera_image):
    bank = ScaleBank(1.0, 4)
    s = lindeberg_scale(camera_image, bank=bank)
    assert s.shape == camera_image.shape
    assert s.min() >= bank.sigma_min and s.max() <= bank.sigma_max
    assert canny(camera_image, s, bank=bank).any()


def test_foerstner_square_corners_at_the_right_pixels():
    img = np.zeros((40, 40))
    img[10:30, 10:30] = 1.0
    corners = detect_corners(img, 1.0)
    assert sorted(map(tuple, corners.tolist())) == [(10, 10), (10, 29), (29, 10), (29, 29)]
    corners = detect_corners(img, np.full(img.shape, 1.0))
    assert len(corners) == 4


def test_foerstner_measures():
    img = np.zeros((40, 40))
    img[10:30, 10:30] = 1.0
    w, q = foerstner(img, 2.0)
    assert q.min() >= 0 and q.max() <= 1
    assert q[20, 10] < 0.05  # straight edge: one gradient direction
    assert q[11, 11] > 0.5  # corner: two directions
    # Paper's w is twice scikit-image's det/tr on the same tensor.
    assert np.all(w >= 0)
    blank_w, blank_q = foerstner(np.zeros((16, 16)), 1.0)
    assert not blank_w.any() and not blank_q.any()


def test_corner_bad_input():
    with pytest.raises(ValueError, match="q_min"):
        detect_corners(np.zeros((8, 8)), q_min=2)
    with pytest.raises(ValueError, match="min_distance"):
        detect_corners(np.zeros((8, 8)), min_distance=0)
    with pytest.raises(ValueError, match="window_sigma"):
        foerstner(np.zeros((8, 8)), window_sigma=-1)
    with pytest.raises(ValueError, match="gamma"):
        lindeberg_scale(np.zeros((8, 8)), gamma=-1)
