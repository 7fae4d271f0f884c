"""Synthetic rectified pairs with exact disparity, occlusion and a textureless patch."""

from __future__ import annotations

from dataclasses import dataclass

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


def ground_pair(seed=0, h=200, w=260, *, a=2.0, gv=0.2, fade=(30, 70), gap=None,
                noise=0.01):
    """Ground seen towards the horizon: disparity ``a + gv v`` (it falls towards the top
    row, as on a ground plane), and a texture whose contrast is zero above row
    ``fade[0]`` and full below ``fade[1]`` (far ground, detail lost with range), and
    zero in the rows ``gap = (r0, r1)`` when given (a textureless band).

    Returns left, right and the left disparity (every left pixel is seen by the right
    camera where ``u - d >= 0``).
    """
    rng = np.random.default_rng(seed)
    pad = 80
    tex = cv2.GaussianBlur(rng.random((h, w + pad)).astype(np.float32), (0, 0), 1.0)
    tex = (tex - tex.mean()) / tex.std()
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    contrast = np.clip((v - fade[0]) / (fade[1] - fade[0]), 0, 1)
    if gap is not None:
        contrast[gap[0]:gap[1]] = 0
    d = a + gv * v

    def render(u_left):
        s = cv2.remap(tex, u_left + pad // 2, v, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        return 0.5 + 0.12 * contrast * s

    # The disparity depends on the row only: right pixel x shows left column x + d.
    left, right = render(u), render(u + d)
    left = np.clip(left + rng.normal(0, noise, left.shape), 0, 1).astype(np.float32)
    right = np.clip(right + rng.normal(0, noise, right.shape), 0, 1).astype(np.float32)
    return left, right, d.astype(np.float64)


# --- photographs warped by a known disparity field ----------------------------------------

PHOTOS = ("camera", "astronaut", "coffee", "rocket", "chelsea", "brick", "grass")


def photo(name: str) -> np.ndarray:
    """A ``skimage.data`` photograph as float32 grey in [0, 1] (shipped, no download)."""
    from skimage import data
    from skimage.color import rgb2gray

    if name not in PHOTOS:
        raise ValueError(f"Unknown photograph {name!r}; choose one of {sorted(PHOTOS)}")
    img = getattr(data, name)()
    img = rgb2gray(img) if img.ndim == 3 else img / 255.0
    return np.ascontiguousarray(img, dtype=np.float32)


@dataclass(frozen=True)
class Layer:
    """A planar surface ``d(u, v) = a + bu u + bv v`` (left-image coordinates) textured with
    a photograph, seen where ``support`` holds: ``None`` (everywhere), ``("rect", r0, r1,
    c0, c1)`` or ``("disk", row, col, radius)``."""

    plane: tuple[float, float, float]
    texture: str
    support: tuple | None = None
    offset: tuple[float, float] = (0.0, 0.0)  # (row, col) of the texture at pixel (0, 0)

    def inside(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        if self.support is None:
            return np.ones(np.broadcast(u, v).shape, bool)
        kind, *p = self.support
        if kind == "rect":
            r0, r1, c0, c1 = p
            return (v >= r0) & (v < r1) & (u >= c0) & (u < c1)
        row, col, radius = p
        return (v - row) ** 2 + (u - col) ** 2 < radius**2

    def disparity(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        a, bu, bv = self.plane
        return a + bu * u + bv * v

    def preimage(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The left column ``u`` this layer shows at right column ``x``: ``u - d(u) = x``."""
        a, bu, bv = self.plane
        return (x + a + bv * v) / (1.0 - bu)


def _zbuffer(layers, x, v):
    """Per pixel: the index of the nearest (largest-disparity) layer that covers right
    column ``x`` (for the left view pass ``identity=True`` via :func:`_front`), and its
    left column."""
    best = np.full(x.shape, -np.inf)
    which = np.full(x.shape, -1)
    where_u = np.zeros(x.shape)
    for i, layer in enumerate(layers):
        u = layer.preimage(x, v)
        d = np.where(layer.inside(u, v), layer.disparity(u, v), -np.inf)
        take = d > best
        best, which, where_u = np.where(take, d, best), np.where(take, i, which), np.where(
            take, u, where_u)
    return which, where_u, best


def _front(layers, u, v):
    """The layer the left camera sees at ``(u, v)``: the nearest one whose support holds."""
    best = np.full(u.shape, -np.inf)
    which = np.full(u.shape, -1)
    for i, layer in enumerate(layers):
        d = np.where(layer.inside(u, v), layer.disparity(u, v), -np.inf)
        take = d > best
        best, which = np.where(take, d, best), np.where(take, i, which)
    return which, best


def _render(layers, textures, which, u, v):
    out = np.zeros(u.shape, np.float32)
    for i, layer in enumerate(layers):
        m = which == i
        if m.any():
            oy, ox = layer.offset
            s = _sample_rc(textures[layer.texture], u + ox, v + oy)
            out[m] = s[m]
    return out


def _sample_rc(tex, u, v):
    return cv2.remap(tex, u.astype(np.float32), v.astype(np.float32), cv2.INTER_CUBIC,
                     borderMode=cv2.BORDER_REFLECT)


def warped_pair(layers, size, *, noise=0.01, seed=0):
    """Render a rectified pair of photo-textured planar layers with a z-buffer.

    The left image shows, at every pixel, the nearest layer whose support holds there; the
    right image shows, at column ``x``, the nearest layer among those whose preimage
    ``u - d(u) = x`` falls in their support (forward warping with a depth test, solved
    exactly per layer). Each image gets its own Gaussian noise of sd ``noise``.

    Returns
    -------
    left, right : (H, W) float32 in [0, 1]
    disparity : (H, W) float64, the true left disparity everywhere
    visible : (H, W) bool, left pixels the right camera sees (not occluded, in view)
    """
    h, w = size
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    textures = {name: photo(name) for name in {layer.texture for layer in layers}}
    front, disparity = _front(layers, u, v)
    left = _render(layers, textures, front, u, v)
    which_r, u_r, _ = _zbuffer(layers, u, v)
    right = _render(layers, textures, which_r, u_r, v)
    # A left pixel is visible when the right camera's depth test at x = u - d picks it.
    x = u - disparity
    seen, _, d_seen = _zbuffer(layers, x, v)
    visible = (x >= 0) & (x <= w - 1) & (seen == front) & (np.abs(d_seen - disparity) < 1e-6)
    rng = np.random.default_rng(seed)
    left = np.clip(left + rng.normal(0, noise, left.shape), 0, 1).astype(np.float32)
    right = np.clip(right + rng.normal(0, noise, right.shape), 0, 1).astype(np.float32)
    return left, right, disparity, visible


def photo_pair(background="camera", foreground="astronaut", *, seed=0, size=(384, 448),
               plane=(8.0, 0.03, 0.02), patch_disparity=None, noise=0.01):
    """A photograph on a slanted plane with a raised fronto-parallel patch of another
    photograph in front of it (it occludes a band of the plane on its left).

    ``plane = (a, bu, bv)``: background disparity ``a + bu u + bv v``. The patch is a
    rectangle a third of the image across, its disparity ``patch_disparity`` (default:
    12 px more than the plane's largest). Returns what :func:`warped_pair` returns.
    """
    h, w = size
    a, bu, bv = plane
    top = a + bu * (w - 1) + bv * (h - 1)
    dp = top + 12.0 if patch_disparity is None else float(patch_disparity)
    rect = ("rect", h // 3, 2 * h // 3, w // 3, 2 * w // 3)
    layers = [Layer(plane, background), Layer((dp, 0.0, 0.0), foreground, rect,
                                              offset=(40.0, 30.0))]
    return warped_pair(layers, size, noise=noise, seed=seed)
