"""Experiment files: complete validation at load (paths and values in the messages),
``[evaluation]``, confined includes, seeds, pickling and the config hash. Nothing renders."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import pickle
import tomllib
from pathlib import Path

import pytest

from harness import config as C
from harness.config import (
    RANGE_BANDS,
    Evaluation,
    experiment_from_dict,
    load_experiment,
    parse_seeds,
    read_experiment_dict,
    shipped_experiments,
)
from harness.pipeline import Method, PipelineConfig
from rangescale import ScaleBank
from rangescale.ordnance import Cues
from scenes.families import family_specs

# --- a small TOML writer (the standard library only reads TOML) ---------------------------

def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(map(_value, v)) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"


def _is_array_of_tables(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dumps(data: dict) -> str:
    lines = [f"{json.dumps(k)} = {_value(v)}" for k, v in data.items()
             if not isinstance(v, dict) and not _is_array_of_tables(v)]
    for k, v in data.items():
        rows = [v] if isinstance(v, dict) else v if _is_array_of_tables(v) else []
        for row in rows:
            lines.append(f"[{json.dumps(k)}]" if isinstance(v, dict) else f"[[{json.dumps(k)}]]")
            lines += [f"{json.dumps(kk)} = {_value(vv)}" for kk, vv in row.items()]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def table1() -> dict:
    """table1's file as data, made plain so that the cases can edit its keys: an explicit
    bank table (the shipped one says "cover"), the pre-tuning size_fraction and no
    per-method threshold rules (the shipped, tuned file sets them)."""
    data = read_experiment_dict("table1")
    data["pipeline"]["bank"] = {"sigma0": 1.0, "levels": 3, "ratio": 2.0}
    data["pipeline"]["size_fraction"] = 0.25
    for m in data["methods"]:
        for key in ("high_quantile", "high_threshold", "low_ratio"):
            m.pop(key, None)
    return data


def write(tmp_path: Path, data: dict, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(dumps(data))
    return path


def test_writer_round_trips(table1):
    assert tomllib.loads(dumps(table1)) == table1


# --- shipped experiments ------------------------------------------------------------------

@pytest.mark.parametrize("name", shipped_experiments())
def test_every_shipped_experiment_loads(name):
    exp = load_experiment(name)
    assert exp.name == name
    assert isinstance(exp.pipeline, PipelineConfig) and isinstance(exp.evaluation, Evaluation)
    assert exp.methods and all(isinstance(m, Method) for m in exp.methods)
    assert set(exp.metrics.values()) <= {"lower", "higher"} and exp.metrics
    # [metrics] holds directions only; the parameters moved to [evaluation].
    assert not set(exp.raw.get("metrics", {})) & {f.name for f in dataclasses.fields(Evaluation)}
    assert exp.seeds == (0,) and exp.seed == 0
    assert exp.pipeline.cues.length >= exp.pipeline.cues.diameter > 0


def test_shipped_evaluation_values_kept():
    """The values moved from [metrics] to [evaluation] unchanged."""
    dot = load_experiment("dotplane").evaluation
    assert (dot.tolerance_px, dot.thresholds, dot.range_bands) == (2.0, 9, (2, 4, 6, 10, 16, 40))
    corners = load_experiment("corners").evaluation
    assert corners.q_min == 0.5 and corners.range_bands == (3, 5, 8, 12, 18, 27, 40)
    sal = load_experiment("salience-ci").evaluation
    assert sal.min_chain == 8 and sal.range_bands == (4, 8, 15, 30)
    holes = load_experiment("holes").evaluation
    assert holes.hole_models == ("dropout", "blobs", "texture", "occlusion", "margin")
    assert holes.fractions == (0.0, 0.1, 0.2, 0.3, 0.45, 0.6)
    assert holes.fills == ("nearest", "inpaint", "diffusion", "none")
    assert holes.matcher_holes is True and holes.tolerance_px == 2.0
    assert load_experiment("holes-ci").evaluation.fractions == (0.0, 0.3)  # overridden
    assert load_experiment("table1").evaluation.range_bands == RANGE_BANDS["recognition"]


def test_objects_built_from_the_file(table1, tmp_path):
    exp = load_experiment("table1")
    # bank = "cover": ratio-2 scales from K / 30 m up to K / 4 m, K = fx * size_fraction * D
    K = 700 * exp.pipeline.size_fraction * 0.23
    assert exp.pipeline.bank.ratio == 2.0 and exp.pipeline.bank.sigma0 == pytest.approx(K / 30)
    assert exp.pipeline.bank.sigma_max >= K / 4 > exp.pipeline.bank.sigma_max / 2
    cues = exp.pipeline.cues  # the shape of the sought item, and the tuned tolerances
    assert (cues.length, cues.diameter) == (1.9, 0.23)
    assert cues.width_tolerance == tuple(table1["cues"]["width_tolerance"])
    assert exp.methods[3] == Method("all", union=("1.0", "2.0", "4.0"))
    data = copy.deepcopy(table1)
    data["methods"] = [{"name": "2", "sigma": 2},
                       {"name": "mine", "detector": "mypkg.edges:detect",
                        "params": {"b": 1, "a": [1, 2], "c": "x"}}]
    data["pipeline"]["matcher"] = "rangescale"
    data["cues"]["width_tolerance"] = [0.4, 1.6]
    exp = load_experiment(write(tmp_path, data))
    assert exp.methods[0].sigma == 2.0 and isinstance(exp.methods[0].sigma, float)
    assert exp.methods[1].params == (("a", (1, 2)), ("b", 1), ("c", "x"))
    assert exp.pipeline.cues.width_tolerance == (0.4, 1.6)


def test_schema_covers_the_dataclasses():
    """Every field of the objects built is a key of its table: nothing is left unsettable."""
    def names(cls):
        return {f.name for f in dataclasses.fields(cls)}

    assert set(C._Cues.model_fields) == names(Cues)
    assert set(C._Bank.model_fields) == names(ScaleBank) | {"cover"}  # cover derives them
    assert names(PipelineConfig) - {"cues"} <= set(C._Pipeline.model_fields)
    assert names(Method) - {"name", "union", "sigma", "baseline", "detector", "params"} <= (
        set(C._Method.model_fields))
    assert set(C._Evaluation.model_fields) == names(Evaluation)


# --- bad input: each raises ValueError naming the key's path and the value ----------------

def _set(path: str, value):
    def apply(d: dict) -> None:
        *head, last = path.split(".")
        for part in head:
            d = d[int(part)] if isinstance(d, list) else d.setdefault(part, {})
        if isinstance(d, list):
            d[int(last)] = value
        else:
            d[last] = value
    return apply


def _drop(path: str):
    def apply(d: dict) -> None:
        *head, last = path.split(".")
        for part in head:
            d = d[int(part)] if isinstance(d, list) else d[part]
        del d[last]
    return apply


def _add_method(**method):
    return lambda d: d["methods"].append(method)


def _both(*changes):
    def apply(d: dict) -> None:
        for change in changes:
            change(d)
    return apply


BAD = [
    ("scenes.cout", _set("scenes.cout", 2), "[scenes].cout", "did you mean 'count'?"),
    ("count float", _set("scenes.count", 2.7), "[scenes].count", "2.7"),
    ("count zero", _set("scenes.count", 0), "[scenes].count", "got 0"),
    ("count bool", _set("scenes.count", True), "[scenes].count", "True"),
    ("counts vs family", _set("scenes.count", [1, 2]), "[scenes]", "2 counts"),
    ("family", _set("scenes.family", "tabel1"), "[scenes].family", "did you mean 'table1'"),
    ("families empty", _set("scenes.family", []), "[scenes].family", "[]"),
    ("seed negative", _set("scenes.seed", -1), "[scenes].seed", "-1"),
    ("seed string", _set("scenes.seed", "0"), "[scenes].seed", "'0'"),
    ("seeds bad", _both(_drop("scenes.seed"), _set("scenes.seeds", "0-x")),
     "[scenes].seeds", "'0-x'"),
    ("seed and seeds", _set("scenes.seeds", [1, 2]), "[scenes]", "not both"),
    ("max_disparity str", _set("pipeline.max_disparity", "128"), "[pipeline].max_disparity",
     "'128'"),
    ("max_disparity 0", _set("pipeline.max_disparity", 0), "[pipeline].max_disparity", "got 0"),
    ("window even", _set("pipeline.stereo_window", 8), "[pipeline].stereo_window", "8"),
    ("window small", _set("pipeline.stereo_window", 1), "[pipeline].stereo_window", "got 1"),
    ("window float", _set("pipeline.stereo_window", 7.0), "[pipeline].stereo_window", "7.0"),
    ("fill", _set("pipeline.fill", "nearst"), "[pipeline].fill", "did you mean 'nearest'"),
    ("fill plug-in", _set("pipeline.fill", "my fill:x"), "[pipeline].fill", "'my fill:x'"),
    ("matcher", _set("pipeline.matcher", "sgbm"), "[pipeline].matcher", "'sgbm'"),
    ("matcher syntax", _set("pipeline.matcher", "pkg.stereo:"), "[pipeline].matcher",
     "'pkg.stereo:'"),
    ("range source", _set("pipeline.range_source", "stero"), "[pipeline].range_source",
     "'stero'"),
    ("quantile 1", _set("pipeline.high_quantile", 1.0), "[pipeline].high_quantile", "1.0"),
    ("quantile 0", _set("pipeline.high_quantile", 0), "[pipeline].high_quantile", "got 0"),
    ("low ratio", _set("pipeline.low_ratio", 1.5), "[pipeline].low_ratio", "1.5"),
    ("size fraction", _set("pipeline.size_fraction", 0.0), "[pipeline].size_fraction", "0.0"),
    ("nan fraction", _set("pipeline.size_fraction", math.nan), "[pipeline].size_fraction",
     "nan"),
    ("sigma0", _set("pipeline.bank.sigma0", 0), "[pipeline.bank].sigma0", "got 0"),
    ("levels float", _set("pipeline.bank.levels", 3.0), "[pipeline.bank].levels", "3.0"),
    ("levels 2", _set("pipeline.bank.levels", 2), "[pipeline.bank].levels", "got 2"),
    ("ratio", _set("pipeline.bank.ratio", 1), "[pipeline.bank].ratio", "got 1"),
    ("bank key", _set("pipeline.bank.sigma_0", 1.0), "[pipeline.bank].sigma_0",
     "did you mean 'sigma0'"),
    ("pipeline not table", _set("pipeline", 3), "pipeline", "got 3"),
    ("cues length missing", _drop("cues.length"), "[cues].length", "missing"),
    ("cues missing", _drop("cues"), "cues", "missing"),
    ("diameter", _set("cues.diameter", -0.2), "[cues].diameter", "-0.2"),
    ("length < diameter", _set("cues.length", 0.1), "[cues]", "0.1"),
    ("width tolerance", _set("cues.width_tolerance", [1.5, 0.5]), "[cues].width_tolerance",
     "[1.5, 0.5]"),
    ("interior edges", _set("cues.max_interior_edges", 1.5), "[cues].max_interior_edges",
     "1.5"),
    ("cues key", _set("cues.lenght", 2.0), "[cues].lenght", "did you mean 'length'"),
    ("sigma name", _set("methods.2.sigma", "varible"), "[[methods]][2].sigma",
     "did you mean 'variable'"),
    ("sigma zero", _set("methods.2.sigma", 0), "[[methods]][2].sigma", "got 0"),
    ("sigma bool", _set("methods.2.sigma", True), "[[methods]][2].sigma", "True"),
    ("two kinds", _set("methods.2.baseline", "sobel"), "[[methods]][2]", "sigma and baseline"),
    ("no kind", _drop("methods.2.sigma"), "[[methods]][2]", "got none"),
    ("union unknown", _set("methods.3.union", ["1.0", "5.0"]), "[[methods]][3].union",
     "'5.0'"),
    ("union empty", _set("methods.3.union", []), "[[methods]][3].union", "[]"),
    ("union twice", _set("methods.3.union", ["1.0", "1.0"]), "[[methods]][3].union",
     "'1.0' twice"),
    ("union of union", _add_method(name="all2", union=["all", "1.0"]),
     "[[methods]][12].union", "'all', which is itself a union"),
    ("union in edges", _both(_set("kind", "edges"), _set("metrics", {}),
                             lambda d: d["methods"].pop()),  # not the true-edges oracle
     "[[methods]][3].union", "'edges'"),
    ("true edges in edges", _both(_set("kind", "edges"), _set("metrics", {}),
                                  _set("methods.3.sigma", 3.0),
                                  lambda d: d["methods"][3].pop("union")),
     "[[methods]][11].edges", "recognition experiments only"),
    ("duplicate name", _set("methods.5.name", "variable"), "[[methods]][5].name",
     "'variable' (also [[methods]][4])"),
    ("empty name", _set("methods.1.name", ""), "[[methods]][1].name", "''"),
    ("detector syntax", _add_method(name="p", detector="nocolon"),
     "[[methods]][12].detector", "'nocolon'"),
    ("params nested", _add_method(name="p", detector="a.b:c", params={"x": {"y": 1}}),
     "[[methods]][12].params", "{'y': 1}"),
    ("params without detector", _add_method(name="p", sigma=1.0, params={"x": 1}),
     "[[methods]][12]", "`params`"),
    ("baseline name", _add_method(name="b", baseline="sobol"), "[[methods]][12].baseline",
     "did you mean 'sobel'"),
    ("baseline in recognition", _add_method(name="b", baseline="sobel"),
     "[[methods]][12].baseline", "'recognition'"),
    ("method key", _set("methods.0.nmae", "x"), "[[methods]][0].nmae", "did you mean 'name'"),
    ("no methods", _set("methods", []), "methods", "[]"),
    ("name escape", _set("name", "../evil"), "name", "'../evil'"),
    ("name slash", _set("name", "runs/x"), "name", "'runs/x'"),
    ("name dots", _set("name", "a..b"), "name", "'a..b'"),
    ("name hidden", _set("name", ".x"), "name", "'.x'"),
    ("top-level key", _set("nmae", "x"), "nmae", "did you mean 'name'"),
    ("kind", _set("kind", "recog"), "kind", "'recog'"),
    ("version", _set("version", 1.5), "version", "1.5"),
    ("metric parameter", _set("metrics.tolerance_px", 2.0), "[metrics].tolerance_px",
     "[evaluation]"),
    ("old matcher key", _set("metrics.matcher", True), "[metrics].matcher", "matcher_holes"),
    ("direction", _set("metrics.fp", "lowr"), "[metrics].fp", "'lowr'"),
    ("evaluation rename", _set("evaluation.matcher", True), "[evaluation].matcher",
     "matcher_holes"),
    ("bands order", _set("evaluation.range_bands", [5, 4]), "[evaluation].range_bands",
     "[5.0, 4.0]"),
    ("bands one", _set("evaluation.range_bands", [5]), "[evaluation].range_bands", "[5.0]"),
    ("bands zero", _set("evaluation.range_bands", [0, 4]), "[evaluation].range_bands[0]",
     "got 0"),
    ("thresholds", _set("evaluation.thresholds", 9.5), "[evaluation].thresholds", "9.5"),
    ("tolerance", _set("evaluation.tolerance_px", -2.0), "[evaluation].tolerance_px", "-2.0"),
    ("fills", _set("evaluation.fills", ["nearest", "zzz"]), "[evaluation].fills", "'zzz'"),
    ("fractions", _set("evaluation.fractions", [0.1, 1.5]), "[evaluation].fractions[1]",
     "1.5"),
    ("hole models", _set("evaluation.hole_models", ["drop"]), "[evaluation].hole_models",
     "did you mean 'dropout'"),
    ("matcher_holes", _set("evaluation.matcher_holes", 1), "[evaluation].matcher_holes",
     "got 1"),
    ("q_min", _set("evaluation.q_min", 1.5), "[evaluation].q_min", "1.5"),
    ("min_chain", _set("evaluation.min_chain", 0), "[evaluation].min_chain", "got 0"),
    # issue 22: a metric typo, documented bounds, method names that would break a table
    ("metric typo", _set("metrics.false_negative", "higher"), "[metrics].false_negative",
     "did you mean 'false_negatives'"),
    ("count huge", _set("scenes.count", 10_000_000), "[scenes].count", "10000000"),
    ("seed huge", _set("scenes.seed", 2**40), "[scenes].seed", str(2**40)),
    ("seeds huge", _both(_drop("scenes.seed"), _set("scenes.seeds", "0-99999")),
     "[scenes].seeds", "'0-99999'"),
    ("seeds array huge", _both(_drop("scenes.seed"), _set("scenes.seeds", list(range(20001)))),
     "[scenes].seeds", "20001 seeds"),
    ("max_disparity huge", _set("pipeline.max_disparity", 100_000), "[pipeline].max_disparity",
     "100000"),
    ("max_disparity wider than the frames", _set("pipeline.max_disparity", 800),
     "[pipeline].max_disparity", "got 800"),
    ("window huge", _set("pipeline.stereo_window", 101), "[pipeline].stereo_window", "101"),
    ("method name pipe", _set("methods.1.name", "a|b"), "[[methods]][1].name", "'a|b'"),
    ("method name newline", _set("methods.1.name", "a\nb"), "[[methods]][1].name",
     "'a\\nb'"),
    ("method name html", _set("methods.1.name", "<b>x</b>"), "[[methods]][1].name",
     "'<b>x</b>'"),
    ("method name formula", _set("methods.1.name", '=HYPERLINK("http://x")'),
     "[[methods]][1].name", "HYPERLINK"),
    ("method name latex", _set("methods.1.name", "\\section{x}"), "[[methods]][1].name",
     "section"),
    ("method name path", _set("methods.1.name", "../x"), "[[methods]][1].name", "'../x'"),
    ("method name long", _set("methods.1.name", "a" * 65), "[[methods]][1].name", "aaaa"),
    ("union member name", _set("methods.3.union", ["1.0", "a|b"]), "[[methods]][3].union",
     "'a|b'"),
    # threshold rules: [pipeline] default and per-method overrides
    ("high_threshold 0", _set("pipeline.high_threshold", 0.0), "[pipeline].high_threshold",
     "got 0.0"),
    ("high_threshold str", _set("pipeline.high_threshold", "0.03"),
     "[pipeline].high_threshold", "'0.03'"),
    ("both high rules", _set("pipeline.high_threshold", 0.03), "[pipeline]",
     "not both; got high_quantile = 0.7, high_threshold = 0.03"),
    ("method quantile", _set("methods.0.high_quantile", 1.0), "[[methods]][0].high_quantile",
     "1.0"),
    ("method threshold", _set("methods.0.high_threshold", -0.1),
     "[[methods]][0].high_threshold", "-0.1"),
    ("method low ratio", _set("methods.4.low_ratio", 0.0), "[[methods]][4].low_ratio",
     "got 0.0"),
    ("method both", _both(_set("methods.0.high_threshold", 0.03),
                          _set("methods.0.high_quantile", 0.8)), "[[methods]][0]",
     "high_quantile = 0.8, high_threshold = 0.03"),
    ("rule on union", _set("methods.3.low_ratio", 0.3), "[[methods]][3]",
     "`low_ratio`: threshold rules are for `sigma` methods only"),
    ("rule on plug-in", _add_method(name="p", detector="a.b:c", high_threshold=0.1),
     "[[methods]][12]", "`high_threshold`"),
    # bank = "cover"
    ("bank word", _set("pipeline.bank", "covr"), "[pipeline].bank", "'covr'"),
    ("cover and sigma0", _set("pipeline.bank", {"cover": True, "sigma0": 1.0}),
     "[pipeline.bank]", "sigma0 = 1.0"),
    ("cover backwards", _set("pipeline.bank", {"cover": [30.0, 4.0]}),
     "[pipeline.bank].cover", "[30.0, 4.0]"),
    ("cover one", _set("pipeline.bank", {"cover": [4.0]}), "[pipeline.bank].cover", "[4.0]"),
    ("cover ratio", _set("pipeline.bank", {"cover": True, "ratio": 1.0}),
     "[pipeline.bank].ratio", "got 1.0"),
    ("cover family", _both(_set("scenes.family", "ordnance"), _set("pipeline.bank", "cover")),
     "[pipeline].bank", "'ordnance' declares no object range interval"),
    ("cover beyond bank", _set("pipeline.bank", {"cover": [0.001, 30.0]}), "[pipeline].bank",
     "levels"),
    # [scenes] clutter
    ("clutter negative", _set("scenes.clutter", -0.1), "[scenes].clutter", "-0.1"),
    ("clutter empty", _set("scenes.clutter", []), "[scenes].clutter", "[]"),
    ("clutter str", _set("scenes.clutter", ["0.1"]), "[scenes].clutter", "['0.1']"),
    ("clutter twice", _set("scenes.clutter", [0.1, 0.1]), "[scenes].clutter", "0.1 twice"),
]


@pytest.mark.parametrize(("change", "where", "what"), [b[1:] for b in BAD],
                         ids=[b[0] for b in BAD])
def test_bad_input_names_the_key_and_the_value(table1, tmp_path, change, where, what):
    data = copy.deepcopy(table1)
    change(data)
    path = write(tmp_path, data)
    with pytest.raises(ValueError) as info:
        load_experiment(path)
    message = str(info.value)
    assert len(message.splitlines()) == 1, message
    assert message.startswith(f"{path}: {where}: "), message
    assert what in message, message


# --- threshold rules, bank = "cover", clutter levels --------------------------------------

def test_threshold_rules_reach_the_methods(table1):
    from harness.pipeline import Thresholds, method_call, method_thresholds

    data = copy.deepcopy(table1)
    data["pipeline"].pop("high_quantile")
    data["pipeline"]["high_threshold"] = 0.05
    data["methods"][0]["high_quantile"] = 0.8  # "1.0": its own adaptive rule
    data["methods"][4]["low_ratio"] = 0.3  # "variable": the default high, its own low
    exp = experiment_from_dict(data)
    cfg = exp.pipeline
    rules = {m.name: method_thresholds(m, cfg) for m in exp.methods if m.sigma is not None}
    assert rules["1.0"] == Thresholds(0.8, None, 0.4)
    assert rules["variable"] == Thresholds(None, 0.05, 0.3)
    assert rules["2.0"] == Thresholds(None, 0.05, 0.4)
    assert method_call(exp.methods[0], cfg)[1]["high_quantile"] == 0.8
    assert method_call(exp.methods[4], cfg)[1]["low_ratio"] == 0.3
    assert exp.config_hash != experiment_from_dict(table1).config_hash


def test_cover_bank_spans_the_family_interval(table1):
    from harness.pipeline import cover_bank

    data = copy.deepcopy(table1)
    data["pipeline"]["bank"] = "cover"
    bank = experiment_from_dict(data).pipeline.bank
    K = 700.0 * 0.25 * 0.23
    assert bank == cover_bank(K, 4.0, 30.0) and bank.ratio == 2.0
    # Every object scale K / R for R in [4, 30] m lies inside the bank, and one level fewer
    # would not reach the nearest.
    assert bank.sigma_min == pytest.approx(K / 30.0) and bank.sigma_max >= K / 4.0
    assert bank.sigma_max / bank.ratio < K / 4.0
    data["pipeline"]["bank"] = {"cover": True, "ratio": 1.5}
    data["pipeline"]["size_fraction"] = 0.5
    fine = experiment_from_dict(data).pipeline.bank
    assert fine == cover_bank(2 * K, 4.0, 30.0, ratio=1.5) and fine.levels == 6
    data["pipeline"]["bank"] = {"cover": [2.0, 32.0]}  # 4 octaves exactly: 5 levels
    assert experiment_from_dict(data).pipeline.bank.levels == 5


def test_cover_bank_bad_input():
    from harness.pipeline import cover_bank

    for args, name in (((0.0, 4, 30), "K"), ((40.0, 30, 4), "near"), ((40.0, -1, 4), "near")):
        with pytest.raises(ValueError, match=name):
            cover_bank(*args)
    with pytest.raises(ValueError, match="ratio"):
        cover_bank(40.0, 4, 30, ratio=1.0)


@pytest.fixture
def clutter_family(monkeypatch):
    """A family that takes ``clutter=`` (names its frames by the level) and one that
    does not."""
    calls = []

    def cluttered(count, seed, *, clutter=0.07):
        calls.append(clutter)
        return [dataclasses.replace(s, name=f"{s.name}@{clutter}")
                for s in family_specs("table1", count, seed)]

    monkeypatch.setitem(C.FAMILIES, "cluttered", cluttered)
    monkeypatch.setitem(C.FAMILIES, "bare", lambda count, seed: family_specs("table1", count,
                                                                             seed))
    return calls


def test_clutter_levels_are_passed_to_the_family(table1, clutter_family):
    data = copy.deepcopy(table1)
    data["scenes"].update(family="cluttered", count=2, clutter=[0.0, 0.2])
    exp = experiment_from_dict(data, seeds=[1000, 1001])
    assert exp.clutter == (0.0, 0.2)
    clutter_family.clear()  # loading reads one spec's rig (the stereo search must fit it)
    names = [s.name for s in exp.scene_specs()]
    assert clutter_family == [0.0, 0.2, 0.0, 0.2]  # seed after seed, level after level
    assert names == ["table1/00@0.0", "table1/01@0.0", "table1/00@0.2", "table1/01@0.2"] * 2
    one = copy.deepcopy(data)
    one["scenes"]["clutter"] = 0.2
    assert experiment_from_dict(one).clutter == (0.2,)
    assert experiment_from_dict(one).config_hash != exp.config_hash
    del one["scenes"]["clutter"]
    assert experiment_from_dict(one).clutter is None
    assert experiment_from_dict(one).config_hash != exp.config_hash


def test_clutter_refused_by_a_family_that_does_not_take_it(table1, clutter_family):
    data = copy.deepcopy(table1)
    data["scenes"].update(family=["cluttered", "bare"], count=[1, 1], clutter=0.07)
    with pytest.raises(ValueError, match=r"\[scenes\]: .*`clutter` = 0.07: scene family "
                                         r"'bare' takes no `clutter=` keyword"):
        experiment_from_dict(data)


def test_grid_files_are_not_experiments():
    assert not [n for n in shipped_experiments() if n.endswith(".grid")]
    assert (C.EXPERIMENTS_DIR / "tune-table1.grid.toml").is_file()


def test_every_error_reported_at_once(table1):
    data = copy.deepcopy(table1)
    data["scenes"]["cout"] = 2
    data["pipeline"]["max_disparity"] = "128"
    data["methods"][0]["sigma"] = -1.0
    with pytest.raises(ValueError) as info:
        experiment_from_dict(data, source="mine")
    lines = str(info.value).splitlines()
    assert len(lines) == 3 and all(line.startswith("mine: ") for line in lines)
    assert {line.split(": ")[1] for line in lines} == {
        "[scenes].cout", "[pipeline].max_disparity", "[[methods]][0].sigma"}


def test_unknown_key_without_a_close_name_lists_the_known_ones(table1):
    data = copy.deepcopy(table1)
    data["scenes"]["zzzz"] = 1
    with pytest.raises(ValueError, match=r"\[scenes\]\.zzzz: unknown key; known keys: "
                                         r"\['family', 'count', 'seed', 'seeds', 'clutter', "
                                         r"'source', 'dir'\]"):
        experiment_from_dict(data)


def test_invalid_toml_is_one_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\n[scenes\n')
    with pytest.raises(ValueError, match="invalid TOML") as info:
        load_experiment(path)
    assert len(str(info.value).splitlines()) == 1


def test_evaluation_checks_in_code_too():
    assert Evaluation(range_bands=[1, 2]).range_bands == (1.0, 2.0)
    with pytest.raises(ValueError, match=r"\[evaluation\]\.range_bands: .*\[2\.0, 1\.0\]"):
        Evaluation(range_bands=(2, 1))
    with pytest.raises(ValueError, match=r"\[evaluation\]\.thresholds"):
        Evaluation.for_kind("edges", thresholds=0)
    assert Evaluation.for_kind("corners").range_bands == RANGE_BANDS["corners"]


# --- includes and paths -------------------------------------------------------------------

def _include(tmp_path: Path, ref: str, where: str = "sub") -> Path:
    folder = tmp_path / where
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "child.toml"
    path.write_text(f'include = {json.dumps(ref)}\nname = "child"\n')
    return path


def test_include_inside_the_folder_and_by_name(tmp_path, table1):
    base = copy.deepcopy(table1)
    base["name"] = "base"
    base["scenes"]["count"] = 2
    (tmp_path / "sub" / "lib").mkdir(parents=True)
    write(tmp_path / "sub" / "lib", base, "base.toml")
    exp = load_experiment(_include(tmp_path, "lib/base.toml"))
    assert (exp.name, exp.count) == ("child", 2)
    exp = load_experiment(_include(tmp_path, "table1-ci"))  # a shipped one, by name
    assert (exp.name, exp.count) == ("child", 6)
    exp = load_experiment(_include(tmp_path, "table1.toml"))  # no such file here: shipped
    assert exp.count == 48


@pytest.mark.parametrize(("ref", "match"), [
    ("../base.toml", r"'\.\.' refused"),
    ("lib/../../base.toml", r"'\.\.' refused"),
    ("/etc/base.toml", "absolute paths are refused"),
    ("~/base.toml", "absolute paths are refused"),
    ("nosuch", "Unknown experiment 'nosuch'"),
    ("lib/table1.toml", "Unknown experiment"),  # a path is never a shipped name
])
def test_include_may_not_escape(tmp_path, table1, ref, match):
    write(tmp_path, table1, "base.toml")
    with pytest.raises(ValueError, match=match):
        load_experiment(_include(tmp_path, ref))


def test_include_absolute_path_refused_even_to_a_real_file(tmp_path, table1):
    target = write(tmp_path, table1, "base.toml")
    with pytest.raises(ValueError, match="absolute paths are refused"):
        load_experiment(_include(tmp_path, str(target)))
    # ... while the same file given at the top (the command line) loads.
    assert load_experiment(target.resolve()).name == "table1"


def test_include_symlink_out_of_the_folder_refused(tmp_path, table1):
    target = write(tmp_path, table1, "base.toml")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "link.toml").symlink_to(target)
    with pytest.raises(ValueError, match="outside"):
        load_experiment(_include(tmp_path, "link.toml"))


def test_include_cycle(tmp_path):
    path = _include(tmp_path, "child.toml")
    with pytest.raises(ValueError, match="include cycle"):
        load_experiment(path)


def test_unknown_top_level_experiment():
    with pytest.raises(ValueError, match="did you mean 'table1'"):
        load_experiment("tabel1")
    with pytest.raises(ValueError, match="Unknown experiment"):
        load_experiment("../harness/experiments/table1")


# --- seeds --------------------------------------------------------------------------------

@pytest.mark.parametrize(("text", "seeds"), [
    ("0-9", tuple(range(10))), ("0,3,5", (0, 3, 5)), ("0-4,10", (0, 1, 2, 3, 4, 10)),
    ("7", (7,)), (" 5 , 3,3 ", (3, 5)), ("2-2", (2,)), ("3-5,4-6", (3, 4, 5, 6)),
    ("1000 - 1002", (1000, 1001, 1002)),
])
def test_parse_seeds(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(("text", "match"), [
    ("", "empty"), ("  ", "empty"), ("-1", "non-negative"), ("3,-2", "non-negative"),
    ("9-0", "backwards; write 0-9"), ("1,,2", "item ''"), ("0,", "item ''"),
    ("a", "item 'a'"), ("1.5", "item '1.5'"), ("0-", "item '0-'"), ("0-3-5", "item '0-3-5'"),
    ("0-1000000", "more than"),
])
def test_parse_seeds_refuses(text, match):
    with pytest.raises(ValueError, match=match):
        parse_seeds(text)


def test_parse_seeds_wants_a_string():
    with pytest.raises(TypeError, match="seeds"):
        parse_seeds(3)


def test_seed_overrides_and_multi_seed_specs():
    exp = load_experiment("holes-ci", seeds="0-2")
    assert exp.seeds == (0, 1, 2) and exp.seed == 0
    expected = [s for seed in (0, 1, 2) for f in ("table1", "dotplane")
                for s in family_specs(f, 1, seed)]
    assert [s.content_hash() for s in exp.scene_specs()] == [
        s.content_hash() for s in expected]
    assert exp.raw["scenes"]["seeds"] == (0, 1, 2) and "seed" not in exp.raw["scenes"]
    one = load_experiment("table1-ci", seed=3)
    assert one.seeds == (3,) and one.raw["scenes"]["seed"] == 3
    assert [s.seed for s in one.scene_specs()] == [s.seed for s in family_specs("table1", 6, 3)]
    assert load_experiment("table1-ci", seeds=[5, 1, 5]).seeds == (1, 5)


def test_seeds_in_the_file(table1):
    data = copy.deepcopy(table1)
    del data["scenes"]["seed"]
    data["scenes"]["seeds"] = "4-5,1"
    assert experiment_from_dict(data).seeds == (1, 4, 5)
    data["scenes"]["seeds"] = [2, 0]
    assert experiment_from_dict(data).seeds == (0, 2)


@pytest.mark.parametrize(("kwargs", "error"), [
    ({"seed": -1}, ValueError), ({"seed": True}, TypeError), ({"seed": 1, "seeds": "2"},
                                                             ValueError),
    ({"seeds": []}, ValueError), ({"seeds": "x"}, ValueError), ({"seeds": [1.5]}, TypeError),
])
def test_bad_seed_overrides(kwargs, error):
    with pytest.raises(error, match="seed"):
        load_experiment("table1-ci", **kwargs)


# --- pickling, immutability, hash ---------------------------------------------------------

@pytest.mark.parametrize("name", ["table1", "holes-ci", "dotplane"])
def test_pickle_round_trip(name):
    exp = load_experiment(name, seeds="0-1")
    back = pickle.loads(pickle.dumps(exp))
    assert back == exp and hash(back) == hash(exp)
    assert back.config_hash == exp.config_hash
    assert json.dumps(back.raw, sort_keys=True) == json.dumps(exp.raw, sort_keys=True)
    # The merged table rebuilds the same experiment (seeds included) without the file.
    assert experiment_from_dict(exp.raw, source=name) == exp


def test_experiment_is_read_only():
    exp = load_experiment("table1-ci")
    with pytest.raises(dataclasses.FrozenInstanceError):
        exp.seeds = (1,)
    with pytest.raises(TypeError, match="read-only"):
        exp.raw["scenes"]["seed"] = 3
    with pytest.raises(TypeError, match="read-only"):
        exp.metrics["f"] = "higher"
    with pytest.raises(dataclasses.FrozenInstanceError):
        exp.evaluation.tolerance_px = 3.0


def test_config_hash_ignores_seeds_and_follows_evaluation(table1):
    base = experiment_from_dict(table1).config_hash
    shipped = load_experiment("table1").config_hash
    assert load_experiment("table1", seed=7).config_hash == shipped
    assert load_experiment("table1", seeds="0-9").config_hash == shipped
    data = copy.deepcopy(table1)
    data["evaluation"] = {"tolerance_px": 2.0}  # the default, written out: same config
    assert experiment_from_dict(data).config_hash == base
    for key, value in [("tolerance_px", 3.0), ("range_bands", [4, 30]),
                       ("matcher_holes", False), ("thresholds", 5)]:
        data["evaluation"] = {key: value}
        assert experiment_from_dict(data).config_hash != base, key
    data = copy.deepcopy(table1)
    data["pipeline"]["max_disparity"] = 96
    assert experiment_from_dict(data).config_hash != base
    assert load_experiment("table1-ci").config_hash != base
