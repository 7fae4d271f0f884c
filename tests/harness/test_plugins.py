"""Plug-in detectors through the harness: the shipped examples in table1-ci, the protocol
enforced per method, and failures that name the method and keep the others."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from harness import plugins
from harness.compare import compare
from harness.runner import RunFailed, run_experiment

ROOT = Path(__file__).parents[2]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def examples_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))


def _ci_copy(tmp_path: Path, extra: str = "") -> Path:
    shutil.copy(EXAMPLES / "regression.toml", tmp_path / "regression.toml")
    path = tmp_path / "regression-ci.toml"
    path.write_text('include = "regression.toml"\nname = "regression-ci"\n'
                    "[scenes]\ncount = 6\n" + extra)
    return path


def test_plugins_run_in_table1_ci_and_compare(tmp_path, frame_cache_root, examples_on_path):
    run = run_experiment(str(_ci_copy(tmp_path)), out=tmp_path / "run", workers=1,
                         cache_root=frame_cache_root, quiet=True)
    results = pd.read_csv(run / "results.csv", dtype={"method": str})
    assert set(results["method"]) == {"variable", "same", "degraded", "cv-canny"}
    by = results.groupby("method")[["false_negatives", "false_positives"]].sum()
    assert (by.loc["same"] == by.loc["variable"]).all()  # the built-in IS the protocol
    assert by.loc["degraded", "false_negatives"] >= by.loc["variable", "false_negatives"]
    same = compare(f"{run}:variable", f"{run}:same")
    assert same.exit_code == 0 and same.pairs[0].verdict == "no significant change"
    assert same.pairs[0].mcnemar.pvalue == 1.0


BAD_DETECTORS = {
    "raises": "def detect(image, range_m, *, fx):\n    raise RuntimeError('my detector broke')\n",
    "wrong_shape": "def detect(image, range_m, *, fx):\n    return np.zeros((3, 3), bool)\n",
    "not_a_result": "def detect(image, range_m, *, fx):\n    return 'edges'\n",
}


def plugin_module(tmp_path: Path, monkeypatch, name: str, source: str) -> str:
    """A plug-in module file on the path (plug-ins run in their own process, which
    imports them by name); ``name`` is unique per test, since that process lives on."""
    folder = tmp_path / "plugins"
    folder.mkdir(exist_ok=True)
    (folder / f"{name}.py").write_text("import numpy as np\n\n" + source)
    monkeypatch.syspath_prepend(str(folder))
    return name


@pytest.mark.parametrize("bad, message", [
    ("raises", "RuntimeError: my detector broke"),
    ("wrong_shape", "recognition needs a rangescale.EdgeResult"),
    ("not_a_result", "returned str"),
])
def test_a_broken_detector_fails_in_one_line_and_the_others_are_kept(
        tmp_path, frame_cache_root, monkeypatch, bad, message):
    mod = plugin_module(tmp_path, monkeypatch, f"broken_plugin_{bad}", BAD_DETECTORS[bad])
    path = tmp_path / "broken.toml"
    path.write_text('include = "table1-ci"\nname = "broken"\n[scenes]\ncount = 2\n'
                    '[[methods]]\nname = "2.0"\nsigma = 2.0\n'
                    f'[[methods]]\nname = "mine"\ndetector = "{mod}:detect"\n')
    with pytest.raises(RunFailed) as info:
        run_experiment(str(path), out=tmp_path / "run", workers=1,
                       cache_root=frame_cache_root, quiet=True)
    assert "method 'mine' failed" in str(info.value) and message in str(info.value)
    results = pd.read_csv(tmp_path / "run" / "results.csv", dtype={"method": str})
    assert set(results["method"]) == {"2.0"} and len(results) == 2  # the others kept


def test_an_unimportable_detector_fails_before_rendering(tmp_path, monkeypatch):
    import scenes.render

    def no_render(spec):  # pragma: no cover - must not be reached
        raise AssertionError("rendered before the plug-in was checked")

    monkeypatch.setattr(scenes.render, "render", no_render)
    path = tmp_path / "missing.toml"
    path.write_text('include = "table1-ci"\nname = "missing"\n'
                    '[[methods]]\nname = "mine"\ndetector = "no_such_module:detect"\n')
    with pytest.raises(ValueError, match=r"method 'mine'.*cannot be imported.*no_such_module"):
        run_experiment(str(path), out=tmp_path / "run", workers=1,
                       cache_root=str(tmp_path / "cache"), quiet=True)


def test_resolve_names_builtins_entry_points_and_references():
    assert plugins.resolve("variable") is plugins.BUILTINS["detector"]["variable"]
    assert plugins.resolve("rangescale.detectors:lindeberg").__name__ == "lindeberg"
    with pytest.raises(ValueError, match="did you mean 'variable'"):
        plugins.resolve("variabel")
    with pytest.raises(ValueError, match="not callable"):
        plugins.resolve("rangescale.detectors:SIZE_FRACTION")
    with pytest.raises(ValueError, match="Unknown plug-in kind"):
        plugins.resolve("x", "renderer")


def test_plugin_filler_and_matcher_run_in_the_holes_experiment(tmp_path, frame_cache_root,
                                                               monkeypatch):
    calls = tmp_path / "calls.txt"
    mod = plugin_module(tmp_path, monkeypatch, "my_holes_plugin", f"""
from rangescale import stereo_match

def _called(what):
    with open({str(calls)!r}, "a") as fh:
        fh.write(what + "\\n")

def fill(range_m, valid):  # the median of the valid range everywhere else
    _called("fill")
    out = np.array(range_m, float)
    out[~valid] = np.median(out[valid])
    return out

def match(left, right, max_disparity, *, window=7):
    _called("match")
    return stereo_match(left, right, max_disparity, window=window)
""")
    path = tmp_path / "holes-plug.toml"
    path.write_text('include = "holes-ci"\nname = "holes-plug"\n'
                    f'[pipeline]\nmatcher = "{mod}:match"\n'
                    f'[evaluation]\nfills = ["nearest", "{mod}:fill"]\n'
                    '[scenes]\nfamily = ["table1"]\ncount = [1]\n')
    run = run_experiment(str(path), out=tmp_path / "run", workers=1,
                         cache_root=frame_cache_root, quiet=True)
    results = pd.read_csv(run / "results.csv")
    assert set(results["fill"]) == {"nearest", f"{mod}:fill"}
    made = calls.read_text().split()
    assert made.count("match") == 1 and made.count("fill") > 0
    err = results.groupby("fill")["range_rel_error"].mean()
    # A constant fill is a worse guess of a ground plane's range than the nearest pixel.
    assert err[f"{mod}:fill"] > err["nearest"]


def test_tune_gives_plugins_the_cue_search_only(tmp_path, frame_cache_root, examples_on_path):
    """In ``harness tune`` a plug-in keeps its own thresholds: one rule ("own") per cue
    point. ``same`` is ``variable``'s detector with ``variable``'s values as a plug-in, so
    its counts equal ``variable``'s at those values, cue point by cue point; ``degraded``
    (another threshold in its params) is filtered on its own, not served ``same``'s."""
    from harness import tune as T

    grid = tmp_path / "tiny.grid.toml"
    grid.write_text("extend = false\nsize_fraction = [0.25, 0.3]\n"
                    "high_quantile = [0.7, 0.8]\nlow_ratio = [0.4]\n"
                    "[cues]\nangle_tolerance_deg = [12.0, 16.0]\n")
    calls = []
    original = T.run_method

    def counting(m, *args, **kwargs):
        calls.append(m.name)
        return original(m, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(T, "run_method", counting)
        try:
            T.tune(str(_ci_copy(tmp_path)), grid, seeds="1000", out=tmp_path / "rec",
                   frames=1, workers=1, cache_root=frame_cache_root, quiet=True)
        except T.TuneFailed as exc:  # a blind method (on one frame) is refused by name...
            assert "cannot tell them from reporting nothing" in str(exc)
    # ... and the counts are kept either way.
    # variable at two K; each plug-in once (size_fraction is not theirs to change).
    assert sorted(calls) == ["cv-canny", "degraded", "same", "variable", "variable"]
    table = pd.read_csv(tmp_path / "rec" / "grid.csv", dtype={"method": str})
    plug = table[table["method"].isin(["same", "degraded", "cv-canny"])]
    assert (plug["rule"] == "own").all() and len(plug) == 3 * 2
    own = table[(table["method"] == "variable") & (table["size_fraction"] == 0.25)
                & (table["rule"] == "q0.7/0.4")].set_index("cue_point")
    same = table[table["method"] == "same"].set_index("cue_point")
    cols = ["false_negatives", "false_positives"]
    assert own[cols].equals(same[cols])


@pytest.mark.parametrize("where", ["detector", "fill", "matcher"])
def test_a_plugin_that_cannot_be_imported_is_refused_before_anything_is_written(
        tmp_path, frame_cache_root, where):
    toml = tmp_path / "plug.toml"
    base = ('include = "table1-ci"\nname = "plug"\n[scenes]\ncount = 1\n'
            '[[methods]]\nname = "2.0"\nsigma = 2.0\n')
    bad = {"detector": '[[methods]]\nname = "mine"\ndetector = "no_such_module:detect"\n',
           "fill": '[pipeline]\nfill = "no_such_module:fill"\n',
           "matcher": '[pipeline]\nmatcher = "no_such_module:match"\n'}[where]
    toml.write_text(base + bad)
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="no_such_module"):
        run_experiment(str(toml), out=out, workers=1, cache_root=frame_cache_root, quiet=True)
    assert not out.exists()  # no run.json, no lock: the corrected config is not refused
    toml.write_text(base)
    run_experiment(str(toml), out=out, workers=1, cache_root=frame_cache_root, quiet=True)
    assert (out / "results.csv").is_file()
