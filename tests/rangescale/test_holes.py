import numpy as np
import pytest

from rangescale.holes import HOLE_MODELS, fill_holes, make_holes


@pytest.fixture(scope="module")
def scene():
    """A 750x500 ground-plane range map with a box in front, and a textured image whose
    upper part is flat."""
    h, w = 500, 750
    v = np.arange(h)[:, None] * np.ones((1, w))
    r = 1.5 / np.sin(np.radians(2 + 38 * v / h))
    r[300:380, 200:400] = 5.0
    rng = np.random.default_rng(0)
    img = rng.random((h, w)) * np.clip(v / h, 0.05, 1)
    return r, img


@pytest.mark.parametrize("model", HOLE_MODELS)
@pytest.mark.parametrize("fraction", [0.05, 0.3, 0.6])
def test_models_hit_their_target_fraction(scene, model, fraction):
    r, img = scene
    valid = make_holes(r.shape, model, fraction, seed=4, image=img, range_m=r)
    assert abs((1 - valid.mean()) - fraction) <= 0.02


@pytest.mark.parametrize("model", HOLE_MODELS)
def test_zero_fraction_leaves_the_map_unchanged(scene, model):
    r, img = scene
    valid = make_holes(r.shape, model, 0.0, seed=4, image=img, range_m=r)
    assert valid.all()
    np.testing.assert_array_equal(fill_holes(r, valid), r)


def test_models_put_holes_where_they_say(scene):
    r, img = scene
    margin = make_holes(r.shape, "margin", 0.1, seed=0)
    assert not margin[:, :75].any() and margin[:, 75:].all()
    texture = make_holes(r.shape, "texture", 0.1, seed=0, image=img)
    assert (~texture[:100]).mean() > 0.3 > (~texture[400:]).mean()
    occ = make_holes(r.shape, "occlusion", 0.02, seed=0, range_m=r)
    holes = np.argwhere(~occ)
    near_box = (holes[:, 0] > 280) & (holes[:, 0] < 400) & (holes[:, 1] > 180) & (
        holes[:, 1] < 420)
    assert near_box.mean() > 0.9
    a = make_holes(r.shape, "blobs", 0.2, seed=1)
    assert np.array_equal(a, make_holes(r.shape, "blobs", 0.2, seed=1))
    assert not np.array_equal(a, make_holes(r.shape, "blobs", 0.2, seed=2))


def test_inpaint_is_accurate_on_range_maps(scene):
    r, _ = scene
    valid = make_holes(r.shape, "dropout", 0.3, seed=3)
    for method in ("nearest", "inpaint"):
        out = fill_holes(r, valid, method=method)
        err = np.median(np.abs(out - r)[~valid] / r[~valid])
        assert err < 0.01, (method, err)


def test_hole_model_bad_input(scene):
    r, _ = scene
    with pytest.raises(ValueError, match="model"):
        make_holes(r.shape, "swiss", 0.1)
    with pytest.raises(ValueError, match="fraction"):
        make_holes(r.shape, "dropout", 1.5)
    with pytest.raises(ValueError, match="image"):
        make_holes(r.shape, "texture", 0.1)
