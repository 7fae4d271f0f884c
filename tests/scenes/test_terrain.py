"""Terrain clutter against its published statistics: the Golombek-Rapp rock population,
the 1/f albedo and relief spectra, the distractors' density, and the `clutter` parameter."""

import itertools
import math

import numpy as np
import pytest
from scipy import integrate, stats

import scenes.render as R
from scenes import NoiseSpec, RigSpec, SceneSpec, family_specs
from scenes.families import TABLE1_CLUTTER, dotplane, ordnance, rockfield, table1
from scenes.meshes import Heightfield
from scenes.rig import build_rig
from scenes.terrain import (
    DEFAULT_CLUTTER,
    ROCK_B_OVER_A,
    ROCK_C_OVER_A,
    cumulative_area_fraction,
    cumulative_number_density,
    golombek_rapp_q,
    rock_axes,
    sample_ground_points,
    sample_rock_diameters,
    trapezoid_area,
)
from scenes.textures import fractal_noise

D_MIN, D_MAX = 0.04, 1.0


def _truncated_cdf(k):
    n_lo, n_hi = cumulative_number_density(np.array([D_MIN, D_MAX]), k)
    return lambda d: (n_lo - cumulative_number_density(np.clip(d, D_MIN, D_MAX), k)) / (
        n_lo - n_hi)


@pytest.mark.parametrize("k", [0.05, DEFAULT_CLUTTER, 0.4])
def test_number_density_integrates_the_area_model(k):
    # N(>D) by quadrature of n(x) = -F'(x) / (pi x^2 / 4), F differentiated numerically.
    def n(x, h=1e-6):
        dF = (cumulative_area_fraction(x + h, k) - cumulative_area_fraction(x - h, k)) / (2 * h)
        return -dF / (np.pi * x**2 / 4)

    for d in (0.02, 0.1, 0.5):
        expect, _ = integrate.quad(n, d, 60.0, limit=200)
        assert cumulative_number_density(d, k) == pytest.approx(expect, rel=1e-5)
    assert cumulative_area_fraction(0.0, k) == pytest.approx(k)
    assert golombek_rapp_q(k) == pytest.approx(1.79 + 0.152 / k)


@pytest.mark.parametrize("k", [0.05, DEFAULT_CLUTTER, 0.4])
def test_sampled_diameters_follow_the_model(k):
    rng = np.random.default_rng(17)
    area = 400.0
    d = sample_rock_diameters(rng, k, area, d_min=D_MIN, d_max=D_MAX)
    # The count is Poisson with the model's mean ...
    mean = area * (cumulative_number_density(D_MIN, k) - cumulative_number_density(D_MAX, k))
    assert abs(len(d) - mean) < 4 * math.sqrt(mean), (len(d), mean)
    assert D_MIN <= d.min() and d.max() <= D_MAX
    # ... and the sizes its distribution (KS at a fixed seed).
    assert stats.kstest(d, _truncated_cdf(k)).pvalue > 0.01


def test_sampled_rocks_cover_the_models_fractional_area():
    # Binned chi-square on the rock-covered area: a large patch, so that the big rocks
    # that carry the area are many; each bin's area has the variance of a compound
    # Poisson sum, n * E[a^2], estimated from the sample.
    k, area = DEFAULT_CLUTTER, 20000.0
    d = sample_rock_diameters(np.random.default_rng(3), k, area, d_min=D_MIN, d_max=D_MAX)
    a = np.pi * d**2 / 4
    edges = np.array([D_MIN, 0.08, 0.16, 0.32, 0.64, D_MAX])
    f = cumulative_area_fraction(edges, k)
    expect = (f[:-1] - f[1:]) * area
    got = np.array([a[(d >= lo) & (d < hi)].sum() for lo, hi in itertools.pairwise(edges)])
    var = np.array([(a[(d >= lo) & (d < hi)] ** 2).sum() for lo, hi in itertools.pairwise(edges)])
    chi2 = float(np.sum((got - expect) ** 2 / var))
    assert stats.chi2.sf(chi2, len(expect)) > 0.01, (got / expect, chi2)


def test_zero_clutter_is_bare_ground():
    assert len(sample_rock_diameters(np.random.default_rng(0), 0.0, 1e4)) == 0
    assert np.all(cumulative_number_density(np.array([0.1, 1.0]), 0.0) == 0)
    assert np.all(cumulative_area_fraction(np.array([0.0, 1.0]), 0) == 0)
    spec = table1(1, 3, clutter=0.0)[0]
    rig = build_rig(spec.rig)
    placed, clutter = R._place_objects(spec, rig, R._relief(spec))
    assert not clutter.has_rocks and not clutter.distractors
    assert len(placed) == 1


def test_rock_axes_keep_the_footprint_and_the_survey_ratios():
    d = np.full(20000, 0.3)
    axes = rock_axes(np.random.default_rng(1), d)
    a, b, c = axes.T
    np.testing.assert_allclose(a * b, d**2)
    assert np.all((c <= b) & (b <= a))
    assert abs(np.mean(b / a) - ROCK_B_OVER_A[0]) < 0.02
    assert abs(np.mean(c / a) - ROCK_C_OVER_A[0]) < 0.03


@pytest.mark.parametrize("half_width", [(1.5, 0.75), (3.0, -0.05), (2.0, 0.0)],
                         ids=["widening", "narrowing", "rectangle"])
def test_ground_points_are_uniform_over_the_trapezoid(half_width):
    w0, w1 = half_width
    box = {"y_near": 1.0, "y_far": 50.0, "half_width": half_width}
    xy = sample_ground_points(np.random.default_rng(2), 200000, **box)
    x, y = xy.T
    assert np.all((y >= 1) & (y <= 50) & (np.abs(x) <= w0 + w1 * y + 1e-12))
    # The fraction of points below each y is that of the area (a KS test on y).
    def cdf(v):
        return (trapezoid_area(y_near=1.0, y_far=np.clip(v, 1.0, 50.0), half_width=half_width)
                / trapezoid_area(**box))
    assert stats.kstest(y, np.vectorize(cdf)).pvalue > 0.01


def test_ground_points_refuse_a_shape_without_area():
    rng = np.random.default_rng(0)
    for bad in [(0.0, 0.0), (1.0, -0.1)]:  # no width; negative width before 50 m
        with pytest.raises(ValueError, match="half_width"):
            sample_ground_points(rng, 10, y_near=1.0, y_far=50.0, half_width=bad)


def _radial_slope(field, f_lo, f_hi):
    """Slope of log power against log frequency, radially averaged in log bins."""
    size = field.shape[0]
    power = np.abs(np.fft.fft2(field)) ** 2
    f = np.fft.fftfreq(size)
    r = np.hypot(f[:, None], f[None, :]).ravel()
    bins = np.geomspace(f_lo, f_hi, 12)
    idx = np.digitize(r, bins)
    centres, means = [], []
    for i in range(1, len(bins)):
        m = idx == i
        if not m.any():  # the lowest log bins may fall between the integer frequencies
            continue
        centres.append(np.exp(np.log(r[m]).mean()))
        means.append(power.ravel()[m].mean())
    return np.polyfit(np.log(centres), np.log(means), 1)[0]


@pytest.mark.parametrize("beta", [2.0, 3.0])
def test_albedo_noise_has_the_power_law_spectrum(beta):
    field = fractal_noise(np.random.default_rng(4), 512, beta, min_wavelength=2.0)
    assert field.mean() == pytest.approx(0, abs=1e-9) and field.std() == pytest.approx(1)
    assert _radial_slope(field, 1 / 256, 1 / 2.5) == pytest.approx(-beta, abs=0.1)
    # Outside the band there is no power.
    band = fractal_noise(np.random.default_rng(4), 256, beta, min_wavelength=8.0)
    power = np.abs(np.fft.fft2(band)) ** 2
    f = np.fft.fftfreq(256)
    assert power[np.hypot(f[:, None], f[None, :]) > 1 / 7.5].max() < 1e-12 * power.max()


def test_relief_waves_carry_the_power_law_per_octave():
    # Variance per octave ~ f**(2 - beta): summed squared weights in octave bins.
    beta = R.RELIEF_BETA
    h = Heightfield(np.random.default_rng(6), 1.0, 4000, (8.0, 128.0), beta=beta)
    f = np.linalg.norm(h.k, axis=1) / (2 * np.pi)
    octaves = np.floor(np.log2(f / f.min())).astype(int)
    var = np.array([np.sum(h.weight[octaves == o] ** 2) for o in range(4)])
    centre = f.min() * 2 ** (np.arange(4) + 0.5)
    slope = np.polyfit(np.log(centre), np.log(var), 1)[0]
    assert slope == pytest.approx(2 - beta, abs=0.15)
    assert h.weight.size == 4000 and np.sum(h.weight**2) == pytest.approx(2.0)


def test_the_gravel_tile_has_a_power_law_spectrum_over_the_octaves():
    from scenes.textures import gravel_texture

    grey = gravel_texture(0).astype(np.float64).mean(-1)
    # Over 0.4-4 m the tile's spectrum lies between the 1/f**2 of its albedo field and
    # the flat spectrum the small pebbles (a dead-leaves layer of 0.8-4 cm discs) add;
    # without the field it would be nearly flat there (measured: -1.45 with, and a
    # slope of -0.09 for the pebbles alone).
    slope = _radial_slope(grey / grey.mean(), 1 / 800, 1 / 80)
    assert -2.0 < slope < -1.2, slope


def _counts(clutter, seeds=range(6)):
    rocks = distractors = 0
    kinds = set()
    for s in seeds:
        spec = table1(1, s, clutter=clutter)[0]
        rig = build_rig(spec.rig)
        _, c = R._place_objects(spec, rig, R._relief(spec))
        rocks += len(c.rock_diameters)
        distractors += len(c.distractors)
        kinds |= {p.spec.kind for p in c.distractors}
    return rocks, distractors, kinds


def test_distractor_and_rock_counts_scale_with_clutter():
    r1, d1, _ = _counts(0.1)
    r4, d4, kinds = _counts(0.4)
    assert kinds == {"stick", "elongated_rock", "furrow"}
    # Distractors are Poisson with a mean proportional to clutter (and a few fall out of
    # view or on the object, equally at both densities).
    assert 2.8 < d4 / d1 < 5.5, (d1, d4)
    assert r4 > r1  # more rocks; not in proportion, as q(k) changes the sizes too


def test_rocks_and_distractors_stay_off_the_objects():
    spec = table1(1, 1)[0]
    rig = build_rig(spec.rig)
    placed, c = R._place_objects(spec, rig, R._relief(spec))
    obj = placed[0]
    axis = obj.pose[:2, 0] / np.linalg.norm(obj.pose[:2, 0])
    rel = c.rocks.vertices[:, :2] - obj.pose[:2, 3]
    along, across = np.abs(rel @ axis), np.abs(rel @ [-axis[1], axis[0]])
    inside = (along < obj.spec.length / 2) & (across < obj.spec.diameter / 2)
    assert not inside.any()


@pytest.mark.parametrize("value, exc", [(-0.1, ValueError), (1.5, ValueError),
                                        (float("nan"), ValueError), ("0.2", TypeError),
                                        (None, TypeError)])
def test_bad_clutter_is_named(value, exc):
    with pytest.raises(exc, match="clutter"):
        SceneSpec("ordnance", 0, clutter=value)
    for family in (table1, ordnance, rockfield):
        with pytest.raises(exc, match="clutter"):
            family(1, 0, clutter=value)


def test_dotplane_refuses_clutter_and_is_bare():
    with pytest.raises(ValueError, match="clutter"):
        dotplane(1, 0, clutter=0.2)
    assert [s.clutter for s in dotplane(2, 0, clutter=0)] == [0.0, 0.0]
    # table1's scenes have their own, calibrated level; the names carry no tag at it.
    table1_specs = family_specs("table1", 2, seed=0)
    assert all(s.clutter == TABLE1_CLUTTER and "-k" not in s.name for s in table1_specs)
    assert DEFAULT_CLUTTER == 0.05
    assert SceneSpec("ordnance", 0, clutter=0).content_hash() == SceneSpec(
        "ordnance", 0, clutter=0.0).content_hash()


@pytest.fixture(scope="module")
def cluttered():
    spec = SceneSpec("ordnance", 8, RigSpec(width=300, height_px=200, fx=280.0),
                     noise=NoiseSpec(0.0, 0.0, 0.0), clutter=0.4,
                     objects=table1(1, 8, rig=RigSpec(width=300, height_px=200,
                                                      fx=280.0))[0].objects)
    return spec, R.render(spec)


def test_rocks_and_distractors_are_in_the_ground_truth(cluttered):
    spec, frame = cluttered
    ids = set(np.unique(frame.instance).tolist())
    assert {R.TERRAIN_ID, 2, R.CLUTTER_ID, R.DISTRACTOR_ID} <= ids
    records = {r["id"]: r for r in frame.records}
    for i in (2, R.CLUTTER_ID, R.DISTRACTOR_ID):
        assert records[i]["pixels"] == np.count_nonzero(frame.instance == i) > 0
    # Every rock's and distractor's top outline, against the farther ground behind it,
    # is an occluding edge (on the nearer side: the rock's).
    for i in (R.CLUTTER_ID, R.DISTRACTOR_ID):
        mask = frame.instance == i
        top = np.zeros_like(mask)
        top[1:] = mask[1:] & (frame.instance[:-1] == R.TERRAIN_ID)
        assert top.any() and frame.edges_occluding[top].all()
    # The alpha-channel ids equal a segmentation pass (as without clutter).
    rig = build_rig(spec.rig)
    relief = R._relief(spec)
    placed, clutter = R._place_objects(spec, rig, relief)
    stage = R._build_stage(spec, rig, relief, placed, clutter)
    seg, _ = R._get_renderer(300, 200).render(
        stage.scene, R.load_pyrender().RenderFlags.SEG, stage.seg_map)
    np.testing.assert_array_equal(R._instance(seg, frame.depth), frame.instance)


def test_clutter_frames_are_deterministic(cluttered):
    spec, frame = cluttered
    again = R.render(spec)
    for k in frame.arrays:
        assert frame.arrays[k].tobytes() == again.arrays[k].tobytes(), k
    assert frame.records == again.records
