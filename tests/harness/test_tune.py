"""``harness tune`` and the threshold rules it searches: re-thresholding agrees with the
detector run with the same rule, development seeds only, grid validation, the search on
one real frame (its counts agree with the pipeline's own recognition), and the written
experiment."""

from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np
import pandas as pd
import pytest

from harness import tune as T
from harness.cli import main
from harness.config import load_experiment
from harness.pipeline import (
    Method,
    PipelineConfig,
    Thresholds,
    apply_thresholds,
    method_thresholds,
    recognise,
    run_method,
)
from harness.scoring import score_frame
from rangescale import ScaleBank, detect_edges, scale_from_range
from rangescale.ordnance import Cues


@pytest.fixture(scope="module")
def scene():
    """A noisy 80 x 120 image with a dark bar, and a ramp of ranges 4-30 m."""
    rng = np.random.default_rng(1000)
    img = 0.5 + 0.05 * rng.standard_normal((80, 120))
    img[30:42, 20:100] -= 0.25
    rows = np.linspace(4.0, 30.0, 80)[::-1]
    return img.astype(np.float32), np.repeat(rows[:, None], 120, 1).astype(np.float32)


@pytest.mark.parametrize("rule", [Thresholds(0.7, None, 0.4), Thresholds(0.85, None, 0.25),
                                  Thresholds(None, 0.03, 0.4), Thresholds(None, 0.1, 0.6)],
                         ids=lambda r: r.label())
def test_rethresholding_equals_the_detector_with_that_rule(scene, rule):
    img, r = scene
    sigma = scale_from_range(r, 40.25, bank=ScaleBank(1.0, 4, 2.0))
    bank = ScaleBank(1.0, 4, 2.0)
    res = detect_edges(img, sigma, bank=bank)  # the default rule, 0.7 / 0.4
    kw = ({"high_threshold": rule.high_threshold} if rule.absolute
          else {"high_quantile": rule.high_quantile})
    direct = detect_edges(img, sigma, bank=bank, low_ratio=rule.low_ratio, **kw)
    again = apply_thresholds(res, rule)
    assert np.array_equal(again.edges, direct.edges)
    assert again.high_threshold == pytest.approx(direct.high_threshold, rel=1e-6)
    assert again.low_threshold == pytest.approx(direct.low_threshold, rel=1e-6)
    assert direct.edges.sum() > 20  # the bar's sides at least, so the check has teeth


def test_run_method_applies_each_methods_rule(scene):
    img, r = scene
    cues = Cues(length=1.9, diameter=0.23)
    cfg = PipelineConfig(cues=cues, high_threshold=0.05)
    constant = Method("2.0", sigma=2.0, low_ratio=0.3)
    own = Method("4.0", sigma=4.0, high_quantile=0.9)
    variable = Method("variable", sigma="variable")
    e = run_method(constant, cfg, img, r, 700.0, need_gradients=True)
    assert np.array_equal(e.edges, detect_edges(img, 2.0, high_threshold=0.05,
                                                low_ratio=0.3).edges)
    assert e.high_threshold == pytest.approx(0.05)
    e = run_method(own, cfg, img, r, 700.0, need_gradients=True)
    assert np.array_equal(e.edges, detect_edges(img, 4.0, high_quantile=0.9).edges)
    e = run_method(variable, cfg, img, r, 700.0, need_gradients=True)
    sigma = scale_from_range(r, 700.0 * 0.25 * 0.23)
    assert np.array_equal(e.edges, detect_edges(img, sigma, high_threshold=0.05).edges)
    assert method_thresholds(Method("x", sigma=1.0), PipelineConfig(cues=cues)) == (
        Thresholds(0.7, None, 0.4))


@pytest.mark.parametrize("kwargs, name", [
    ({"high_quantile": 0.7, "high_threshold": 0.1}, "not both"),
    ({"high_quantile": 1.0}, "high_quantile"),
    ({"high_threshold": 0.0}, "high_threshold"),
    ({"low_ratio": 1.5}, "low_ratio"),
])
def test_method_rule_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        Method("m", sigma=1.0, **kwargs)


def test_rules_only_for_sigma_methods():
    with pytest.raises(ValueError, match="`sigma` methods only"):
        Method("p", detector="a:b", low_ratio=0.3)
    with pytest.raises(ValueError, match="exactly one"):
        Thresholds(None, None, 0.4)


# --- development seeds only ---------------------------------------------------------------

@pytest.mark.parametrize("seeds, bad", [("0-3", "0"), ("999", "999"), ("1000,2000", "2000"),
                                        ("1998-2001", "2000")])
def test_seeds_outside_development_are_refused(seeds, bad, capsys):
    with pytest.raises(ValueError, match=rf"development seeds 1000-1999 .* got {bad} in"):
        T.dev_seeds(seeds)
    code = main(["tune", "table1-ci", "--grid", "harness/experiments/tune-table1.grid.toml",
                 "--seeds", seeds, "--out", "unused"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "development seeds 1000-1999" in err and "Traceback" not in err
    assert T.dev_seeds("1000-1003,1999") == (1000, 1001, 1002, 1003, 1999)


# --- the grid file ------------------------------------------------------------------------

def test_shipped_grid_loads_in_order():
    grid = T.load_grid("harness/experiments/tune-table1.grid.toml")
    exp = load_experiment("table1")
    rules = grid.rules(exp)
    assert len(rules) == (len(grid.high_quantile) + len(grid.high_threshold)) * len(
        grid.low_ratio)
    assert rules[0] == Thresholds(grid.high_quantile[0], None, grid.low_ratio[0])
    assert rules[-1] == Thresholds(None, grid.high_threshold[-1], grid.low_ratio[-1])
    points = grid.cue_points(exp)
    keys = dict(grid.cues)
    assert len(points) == len(keys["width_tolerance"]) * len(keys["angle_tolerance_deg"])
    # The last key varies fastest.
    assert points[1].angle_tolerance_deg == keys["angle_tolerance_deg"][1]
    assert points[0].length == 1.9 and points[0].width_tolerance == (0.5, 1.5)
    assert grid.fp_budget == 0.6


@pytest.mark.parametrize("text, where", [
    ("size_fractoin = [0.2]", "size_fractoin: unknown key"),
    ("size_fraction = []", "size_fraction: must list at least one value"),
    ("high_quantile = [0.7, 1.0]", "high_quantile.1"),
    ("high_threshold = [0.02, 0.02]", "high_threshold: lists a value twice"),
    ("low_ratio = ['0.4']", "low_ratio.0"),
    ("[cues]\nwidth_tol = [[0.5, 1.5]]", "cues.width_tol: unknown cue"),
    ("[cues]\nwidth_tolerance = [[1.5, 0.5]]", "cues.width_tolerance: bad value"),
    ("[cues]\nangle_tolerance_deg = [120.0]", "cues.angle_tolerance_deg: bad value 120.0"),
    ("[cues]\nlength = [2.0]", "cues.length: unknown cue"),
])
def test_bad_grid_names_the_key(tmp_path, text, where):
    path = tmp_path / "g.grid.toml"
    path.write_text(text + "\n")
    with pytest.raises(ValueError) as info:
        T.load_grid(path)
    message = str(info.value)
    assert len(message.splitlines()) == 1 and f"{path}: {where}" in message, message


def test_detector_keys_share_what_size_fraction_does_not_change():
    exp = load_experiment("table1")
    a = dataclasses.replace(exp.pipeline, size_fraction=0.2)
    b = dataclasses.replace(exp.pipeline, size_fraction=0.3, bank=ScaleBank(1.0, 4, 2.0))
    by = {m.name: m for m in exp.methods}
    assert T.detector_key(by["2.0"], a) == T.detector_key(by["2.0"], b)  # no bank, no K
    assert T.detector_key(by["2.0"], a) != T.detector_key(by["4.0"], a)
    assert T.detector_key(by["variable"], a) != T.detector_key(
        by["variable"], dataclasses.replace(a, size_fraction=0.3))
    assert T.detector_key(by["lindeberg"], a) == T.detector_key(
        by["lindeberg"], dataclasses.replace(a, size_fraction=0.3))
    assert T.detector_key(by["lindeberg"], a) != T.detector_key(by["lindeberg"], b)
    # The method's own rule is not part of what is filtered.
    other = dataclasses.replace(by["2.0"], high_quantile=None, high_threshold=0.1)
    assert T.detector_key(other, a) == T.detector_key(by["2.0"], a)


# --- the search on one real frame ---------------------------------------------------------

TINY = """extend = false
size_fraction = [0.2, 0.25]
high_quantile = [0.7]
high_threshold = [0.04]
low_ratio = [0.4]
[cues]
angle_tolerance_deg = [12.0, 16.0]
"""


@pytest.fixture(scope="module")
def tuned(tmp_path_factory, frame_cache_root):
    """A tiny grid on the first frame of development seed 1000 (one render when cold),
    with a count of the detector calls."""
    out = tmp_path_factory.mktemp("tune")
    grid = out / "tiny.grid.toml"
    grid.write_text(TINY)
    calls = []
    original = T.run_method

    def counting(m, cfg, *args, **kwargs):
        calls.append((m.name, cfg.size_fraction))
        return original(m, cfg, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(T, "run_method", counting)
        record = T.tune("table1-ci", grid, seeds="1000", out=out / "rec", frames=1, workers=1,
                        cache_root=frame_cache_root, quiet=True,
                        write=out / "table1-tuned.toml")
    return record, out, calls, frame_cache_root


def test_tune_writes_every_point_and_method(tuned):
    record, out, calls, _ = tuned
    table = pd.read_csv(out / "rec" / "grid.csv")
    # 8 tuned methods (not the union "all"); 2 rules x 2 cue points each; `variable` also
    # x 2 size fractions, and so does `lindeberg`, whose bank (table1's bank = "cover")
    # follows K.
    assert set(table["method"]) == {"1.0", "2.0", "4.0", "0.8", "1.6", "3.2", "variable",
                                    "lindeberg"}
    assert len(table) == 6 * 2 * 2 + 2 * 2 * 2 * 2
    # one frame: the budget is 0.6 false positives in all
    assert (table["within_budget"] == (table["false_positives"] <= 0.6)).all()
    assert table.loc[table["method"] == "2.0", "size_fraction"].isna().all()
    # Filtering ran once per distinct call: 6 constants, lindeberg and variable at 2 K.
    assert sorted(calls) == sorted([(n, 0.2) for n in ("1.0", "2.0", "4.0", "0.8", "1.6",
                                                       "3.2", "lindeberg", "variable")]
                                   + [("variable", 0.25), ("lindeberg", 0.25)])
    assert record["seeds"] == [1000] and record["frames"] == 1
    assert record["git_revision"] and record["code_digest"]
    saved = json.loads((out / "rec" / "choice.json").read_text())
    assert saved["choice"] == json.loads(json.dumps(record["choice"]))
    assert saved["grid"] == T.load_grid(out / "tiny.grid.toml").to_dict()


def test_the_choice_is_the_fewest_misses_within_the_budget(tuned):
    record, out, _, _ = tuned
    table = pd.read_csv(out / "rec" / "grid.csv")
    choice = record["choice"]
    budget = record["fp_budget_per_frame"] * record["frames"]

    def best(rows):
        within = rows[rows["false_positives"] <= budget]
        if len(within):
            return within.sort_values(["false_negatives", "false_positives"],
                                      kind="stable").iloc[0]
        return rows.sort_values(["false_positives", "false_negatives"], kind="stable").iloc[0]

    at = table[table["angle_tolerance_deg"] == choice["cues"]["angle_tolerance_deg"]]
    var = at[at["method"] == "variable"]
    by_sf = {sf: tuple(best(g)[["false_negatives", "false_positives"]])
             for sf, g in var.groupby("size_fraction")}
    assert by_sf[choice["size_fraction"]] == min(by_sf.values())
    for name, pick in choice["methods"].items():
        rows = at[at["method"] == name]
        if name == "variable":
            rows = rows[rows["size_fraction"] == choice["size_fraction"]]
        want = best(rows)
        assert (pick["false_negatives"], pick["false_positives"]) == (
            want["false_negatives"], want["false_positives"])
        assert pick["within_budget"] == bool(want["false_positives"] <= budget)
    per_cue = choice["summed_false_negatives_per_cue_point"]
    assert choice["summed_false_negatives"] == min(per_cue) == per_cue[choice["cue_point"]]


def test_a_blind_choice_is_refused():
    # Reporting nothing misses both objects within any budget: a method no better is
    # refused by name.
    choice = {"methods": {"2.0": {"false_negatives": 2}, "variable": {"false_negatives": 1}}}
    with pytest.raises(T.TuneFailed, match=r"\['2.0'\].*cannot tell them from reporting"):
        T._refuse_blindness(choice, 2, 0.6)
    T._refuse_blindness(choice | {"methods": {"variable": {"false_negatives": 1}}}, 2, 0.6)


def test_a_choice_on_the_grid_edge_widens_the_grid():
    grid = T.Grid(size_fraction=(0.2, 0.25), high_quantile=(0.7, 0.8),
                  high_threshold=(0.02, 0.04), low_ratio=(0.4, 0.5),
                  cues=(("angle_tolerance_deg", (8.0, 12.0)),
                        ("width_tolerance", ((0.5, 1.5), (0.6, 1.4)))))
    choice = {"size_fraction": 0.25, "cues": {"angle_tolerance_deg": 8.0,
                                              "width_tolerance": [0.5, 1.5]},
              "methods": {"2.0": {"rule": {"high_threshold": 0.04, "low_ratio": 0.4}},
                          "lindeberg": {"rule": {"high_quantile": 0.8, "low_ratio": 0.5}}}}
    wider, said = T.extend_grid(grid, choice)
    assert wider.high_threshold == (0.02, 0.04, 0.08)  # geometric
    assert wider.high_quantile == (0.7, 0.8, 0.9)  # arithmetic, inside (0, 1)
    assert wider.low_ratio == (0.3, 0.4, 0.5, 0.6)  # both edges were chosen
    assert wider.size_fraction == (0.2, 0.25, 0.3125)
    assert dict(wider.cues)["angle_tolerance_deg"] == (4.0, 8.0, 12.0)
    assert dict(wider.cues)["width_tolerance"] == ((0.5, 1.5), (0.6, 1.4))  # pairs stay
    assert len(said) == 6 and "high_threshold for 2.0 at 0.04" in said
    # Interior choices, or a bound of the parameter, leave the grid alone.
    inner = dataclasses.replace(grid, high_threshold=(0.02, 0.04, 0.08),
                                size_fraction=(0.2, 0.25, 0.3), low_ratio=(0.3, 0.4, 0.5, 1.0),
                                high_quantile=(0.7, 0.8, 0.9),
                                cues=(("angle_tolerance_deg", (4.0, 8.0, 12.0)),))
    calm = {"size_fraction": 0.25, "cues": {"angle_tolerance_deg": 8.0},
            "methods": {"2.0": {"rule": {"high_threshold": 0.04, "low_ratio": 1.0}}}}
    assert T.extend_grid(inner, calm) is None
    assert T._extend((0.8, 0.9), 0.9, geometric=False, hi=1.0, hi_open=True) is None


def test_tune_counts_agree_with_the_pipeline(tuned):
    """At a grid point, the counts are those of the runner's recognition (``recognise``
    then ``score_frame``) on the same frame with the experiment set to that point."""
    _record, out, _, root = tuned
    from harness.config import experiment_from_dict, read_experiment_dict
    from harness.pipeline import frame_range
    from scenes import frame_cache

    # table1-ci at one point of the tiny grid: rule q0.7/0.4 for every method, K at
    # size_fraction 0.25, the angle tolerance 12 (the width tolerance is the file's).
    data = read_experiment_dict("table1-ci")
    for m in data["methods"]:
        for key in ("high_quantile", "high_threshold", "low_ratio"):
            m.pop(key, None)
    data["pipeline"].update(high_quantile=0.7, low_ratio=0.4, size_fraction=0.25)
    data["cues"]["angle_tolerance_deg"] = 12.0
    exp = experiment_from_dict(data, seeds=[1000])
    spec = exp.scene_specs()[0]
    cache = frame_cache(root)
    frame = cache.get(spec)
    r, _ = frame_range(frame, exp.pipeline, frame_key=cache.key(spec), cache_root=root)
    found = recognise(frame, exp.methods, exp.pipeline, r)
    cands, errors = found.candidates, found.errors
    assert not errors
    table = pd.read_csv(out / "rec" / "grid.csv")
    own = table[(table["angle_tolerance_deg"] == 12.0) & (table["rule"] == "q0.7/0.4")
                & (table["size_fraction"].isna() | (table["size_fraction"] == 0.25))]
    assert len(own) == 8
    for row in own.itertuples():
        s = score_frame(cands[row.method], frame.instance, frame.records, frame.rig["fx"])
        assert (row.false_negatives, row.false_positives) == (s.false_negatives,
                                                              s.false_positives), row.method


def test_written_experiment_loads_with_the_choice(tuned):
    record, out, _, _ = tuned
    path = out / "table1-tuned.toml"
    text = path.read_text()
    assert text.startswith("# Tuned by `harness tune` on development seeds 1000")
    assert str(out / "rec" / "choice.json") in text
    exp = load_experiment(path)
    assert record["written"] == {"path": str(path), "config_hash": exp.config_hash}
    choice = record["choice"]
    assert exp.name == "table1-tuned" and exp.seeds == (0,)
    assert exp.pipeline.size_fraction == choice["size_fraction"]
    assert exp.pipeline.cues.angle_tolerance_deg == choice["cues"]["angle_tolerance_deg"]
    for m in exp.methods:
        if m.union or m.edges:
            continue
        twin = "2.0" if m.name == "2.0-truerange" else (
            "variable" if m.name == "variable-truerange" else m.name)  # oracles: the twin's
        rule = choice["methods"][twin]["rule"]
        assert method_thresholds(m, exp.pipeline) == Thresholds(
            rule.get("high_quantile"), rule.get("high_threshold"), rule["low_ratio"])
    assert tomllib.loads(text)["methods"][3] == {"name": "all", "union": ["1.0", "2.0", "4.0"]}


def test_a_second_run_reuses_every_frame(tuned, monkeypatch):
    record, out, _, root = tuned
    calls = []

    def refuse(job):
        calls.append(job)
        raise RuntimeError("not to be computed again")

    monkeypatch.setattr(T, "tune_frame", refuse)
    again = T.tune("table1-ci", out / "tiny.grid.toml", seeds="1000", out=out / "rec",
                   frames=1, workers=1, cache_root=root, quiet=True)
    assert calls == [] and again["timings"]["frames_reused"] == 1
    assert again["choice"] == json.loads(json.dumps(record["choice"]))
    # Another grid is another key: the frame is computed again (here, it fails).
    (out / "other.grid.toml").write_text(TINY.replace("[0.7]", "[0.75]"))
    with pytest.raises(T.TuneFailed, match="1 of 1 frames failed"):
        T.tune("table1-ci", out / "other.grid.toml", seeds="1000", out=out / "rec", frames=1,
               workers=1, cache_root=root, quiet=True)
    assert len(calls) == 1


def test_operating_points_read_the_whole_trade_off():
    from harness.tune import operating_points

    grid = pd.DataFrame({"method": ["b", "a", "a", "a", "b"],
                         "false_negatives": [7, 9, 4, 2, 6],
                         "false_positives": [5, 0, 3, 20, 1]})
    table = operating_points(grid, 4, budgets=(0.0, 1.0, 5.0))
    assert list(table.index) == ["b", "a"]  # the grid's order
    assert table.loc["a"].tolist() == [9.0, 4.0, 2.0]  # fewest misses with fp <= 0, 4, 20
    assert np.isnan(table.loc["b", "fp<=0/frame"]) and table.loc["b"].tolist()[1:] == [6.0, 6.0]
    with pytest.raises(ValueError, match="frames"):
        operating_points(grid, 0)
