import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rangescale.holes import FILL_METHODS, HOLE_MODELS, fill_holes, make_holes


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


# --- argument checks and properties ------------------------------------------------------

FAST = settings(derandomize=True, max_examples=25, deadline=None)


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"fraction": float("nan")}, ValueError, "fraction"),
    ({"fraction": -0.1}, ValueError, "fraction"),
    ({"fraction": "0.2"}, TypeError, "fraction"),
    ({"seed": -1}, ValueError, "seed"),
    ({"seed": 1.5}, TypeError, "seed"),
    ({"shape": (0, 5)}, ValueError, r"shape\[0\]"),
    ({"shape": (5, float("inf"))}, ValueError, r"shape\[1\]"),
    ({"shape": (5,)}, ValueError, "shape"),
    ({"shape": (5, 6), "model": "texture", "image": np.zeros((6, 5))}, ValueError, "image"),
    ({"shape": (5, 6), "model": "occlusion", "range_m": np.ones((5, 7))}, ValueError,
     "range_m"),
])
def test_make_holes_bad_arguments(kwargs, error, match):
    args = {"shape": (8, 9), "model": "dropout", "fraction": 0.2, **kwargs}
    with pytest.raises(error, match=match):
        make_holes(args.pop("shape"), args.pop("model"), args.pop("fraction"), **args)


@pytest.mark.parametrize(("values", "valid", "error", "match"), [
    (np.ones(5), None, ValueError, "values"),
    (np.ones((0, 3)), None, ValueError, "values"),
    (np.ones((3, 3), complex), None, TypeError, "values"),
    (np.array([["a", "b"]]), None, TypeError, "values"),
    (np.ones((3, 3)), np.ones((3, 4), bool), ValueError, "valid"),
    (np.ones((3, 3)), np.ones((3, 3)), TypeError, "valid"),
])
def test_fill_holes_bad_arguments(values, valid, error, match):
    with pytest.raises(error, match=match):
        fill_holes(values, valid)


@FAST
@given(h=st.integers(1, 30), w=st.integers(1, 30), model=st.sampled_from(HOLE_MODELS),
       fraction=st.floats(0, 1), seed=st.integers(0, 2**31))
def test_make_holes_gives_a_mask_of_the_shape(h, w, model, fraction, seed):
    rng = np.random.default_rng(seed)
    r = rng.uniform(1, 50, (h, w))
    valid = make_holes((h, w), model, fraction, seed=seed, image=rng.random((h, w)),
                       range_m=r)
    assert valid.shape == (h, w) and valid.dtype == bool
    if fraction == 0:
        assert valid.all()


@FAST
@given(h=st.integers(1, 25), w=st.integers(1, 25), method=st.sampled_from(
    sorted(FILL_METHODS)), seed=st.integers(0, 2**31))
def test_fill_holes_fills_everything_within_the_valid_range(h, w, method, seed):
    rng = np.random.default_rng(seed)
    values = rng.uniform(2, 9, (h, w))
    valid = rng.random((h, w)) < 0.5
    valid.flat[rng.integers(h * w)] = True
    out = fill_holes(values, valid, method=method)
    assert out.shape == (h, w) and out.dtype == np.float64 and np.isfinite(out).all()
    np.testing.assert_array_equal(out[valid], values[valid])
    lo, hi = values[valid].min(), values[valid].max()
    assert out.min() >= lo - 1e-3 * hi and out.max() <= hi * (1 + 1e-3)
