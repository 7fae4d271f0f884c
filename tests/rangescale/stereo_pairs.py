"""Synthetic rectified pairs with exact disparity, occlusion and a textureless patch."""

from __future__ import annotations

import cv2
import numpy as np


def _texture(rng, h, w, blur=1.0):
    t = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), blur)
    return (t - t.min()) / (t.max() - t.min())


def _sample(tex, u, rows):
    return cv2.remap(tex, u.astype(np.float32), rows.astype(np.float32), cv2.INTER_CUBIC,
                     borderMode=cv2.BORDER_REFLECT)


def layered_pair(seed=0, h=240, w=320, plane=(12.0, 0.03), box=(60, 150, 80, 160),
                 box_disparity=40.0, flat=None):
    """A slanted background plane ``d(u) = a + b u`` and a fronto-parallel box.

    Returns left, right, the left disparity, and the mask of left pixels the right image
    sees (the rest are occluded or off the right image).
    """
    rng = np.random.default_rng(seed)
    a, b = plane
    r0, r1, c0, c1 = box
    pad = 200
    tex_bg, tex_fg = _texture(rng, h, w + pad), _texture(rng, h, w + pad)
    if flat is not None:  # a textureless patch of the background, in left coordinates
        fr0, fr1, fc0, fc1 = flat
        tex_bg[fr0:fr1, fc0 + pad // 2: fc1 + pad // 2] = 0.5
    rows = np.repeat(np.arange(h)[:, None], w, 1)
    u = np.repeat(np.arange(w, dtype=np.float64)[None, :], h, 0)
    in_box = (rows >= r0) & (rows < r1) & (u >= c0) & (u < c1)
    left = np.where(in_box, _sample(tex_fg, u + pad // 2, rows),
                    _sample(tex_bg, u + pad // 2, rows))
    # Right pixel x shows the background point with left coordinate (x + a) / (1 - b),
    # unless the box (disparity box_disparity) covers it.
    u_bg = (u + a) / (1 - b)
    x_box = u + box_disparity
    in_box_r = (rows >= r0) & (rows < r1) & (x_box >= c0) & (x_box < c1)
    right = np.where(in_box_r, _sample(tex_fg, x_box + pad // 2, rows),
                     _sample(tex_bg, u_bg + pad // 2, rows))
    disparity = np.where(in_box, box_disparity, a + b * u)
    x_of_left = u - disparity
    hidden = ~in_box & (rows >= r0) & (rows < r1) & (x_of_left + box_disparity >= c0) & (
        x_of_left + box_disparity < c1)
    visible = ~hidden & (x_of_left >= 0)
    return left.astype(np.float32), right.astype(np.float32), disparity, visible
