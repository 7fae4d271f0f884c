"""harness.compare on synthetic outcome and false-positive tables (no rendering)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.compare import (
    Comparison,
    compare,
    compare_methods,
    load_run,
    missed_sheet,
    parse_ref,
)
from harness.stats import mcnemar_exact

N = 48


def _outcomes(hits: dict[str, np.ndarray], *, per_frame: int = 1, seed: int = 0,
              frames: int | None = None) -> pd.DataFrame:
    """Rows for ``frames`` frames with ``per_frame`` objects each; ``hits[m]`` per object."""
    frames = frames if frames is not None else N // per_frame
    rows = []
    for m, hit in hits.items():
        for i in range(frames * per_frame):
            f, j = divmod(i, per_frame)
            rows.append({"experiment": "toy", "seed": seed, "scene": f"toy/{f:02d}",
                         "scene_hash": f"{f:016x}", "frame_seed": 1000 + f, "method": m,
                         "object_id": j + 1, "range_m": 4.0 + 0.5 * i,
                         "yaw_deg": (15.0 * i) % 180, "los_angle_deg": 30.0,
                         "hit": bool(hit[i]), "candidate": 0 if hit[i] else -1})
    return pd.DataFrame(rows)


def _fps(counts: dict[str, np.ndarray], *, seed: int = 0) -> pd.DataFrame:
    rows = []
    for m, per_frame in counts.items():
        for f, k in enumerate(per_frame):
            for c in range(int(k)):
                rows.append({"experiment": "toy", "seed": seed, "scene": f"toy/{f:02d}",
                             "scene_hash": f"{f:016x}", "frame_seed": 1000 + f, "method": m,
                             "candidate": c + 1, "x": 10.0 * c, "y": 5.0, "range_m": 9.0})
    return pd.DataFrame(rows, columns=["experiment", "seed", "scene", "scene_hash",
                                       "frame_seed", "method", "candidate", "x", "y",
                                       "range_m"])


def _run(path: Path, outcomes: pd.DataFrame, fps: pd.DataFrame) -> Path:
    """A run folder of these tables, with the manifest and the results.csv that agree
    with them (a run is read and checked as a whole)."""
    path.mkdir(parents=True, exist_ok=True)
    outcomes.to_csv(path / "outcomes.csv", index=False)
    fps.to_csv(path / "false_positives.csv", index=False)
    key = ["seed", "scene_hash", "method"]
    results = outcomes.groupby(key, sort=False).agg(
        scene=("scene", "first"), objects=("hit", "size"),
        false_negatives=("hit", lambda h: int((~h.astype(bool)).sum()))).reset_index()
    counts = fps.groupby(key).size()
    results["false_positives"] = [int(counts.get(tuple(k), 0))
                                  for k in results[key].itertuples(index=False)]
    results.to_csv(path / "results.csv", index=False)
    (path / "manifest.json").write_text(json.dumps({
        "experiment": "toy", "kind": "recognition",
        "tasks": {"expected": sorted(set(results["scene_hash"])),
                  "finished": sorted(set(results["scene_hash"]))}}))
    return path


def _hits(missed: list[int] | range, n: int = N) -> np.ndarray:
    h = np.ones(n, bool)
    h[list(missed)] = False
    return h


FP = np.tile([0, 1, 2, 1], N // 4)  # 48 FPs over 48 frames


@pytest.fixture
def runs(tmp_path):
    a = _run(tmp_path / "a", _outcomes({"2.0": _hits([0, 1]), "variable": _hits([0])}),
             _fps({"2.0": FP, "variable": FP}))
    # B newly misses objects 10..21 with 2.0: 12 more of 48
    b = _run(tmp_path / "b", _outcomes({"2.0": _hits([0, 1, *range(10, 22)]),
                                        "variable": _hits([0]), "lindeberg": _hits([])}),
             _fps({"2.0": FP, "variable": FP, "lindeberg": FP}))
    return a, b


def test_parse_ref(tmp_path):
    assert parse_ref("runs/x:2.0") == parse_ref("runs/x:2.0")
    r = parse_ref("runs/x:2.0")
    assert (str(r.run), r.method) == ("runs/x", "2.0")
    assert parse_ref("runs/x").method is None
    odd = tmp_path / "run:1"
    odd.mkdir()
    assert parse_ref(str(odd)).method is None  # an existing folder is a bare run
    assert parse_ref(f"{odd}:variable").method == "variable"
    for bad in ("", "runs/x:", ":2.0"):
        with pytest.raises(ValueError, match="RUN:METHOD"):
            parse_ref(bad)


def test_twelve_more_misses_of_48_is_a_regression(runs):
    a, b = runs
    result = compare(f"{a}:2.0", f"{b}:2.0", resamples=2000)
    (p,) = result.pairs
    assert (p.misses_a, p.misses_b, p.objects, p.frames) == (2, 14, 48, 48)
    assert (p.mcnemar.b, p.mcnemar.c) == (12, 0)
    assert p.mcnemar.pvalue == pytest.approx(mcnemar_exact(12, 0)) and p.mcnemar.pvalue < 0.05
    assert p.verdict == "regressed" and result.exit_code == 1
    assert p.misses_per_frame.estimate == pytest.approx(12 / 48)
    assert p.misses_per_frame.low > 0
    assert [r["object_id"] for r in p.newly_missed] == ["1"] * 12
    assert [r["scene"] for r in p.newly_missed] == [f"toy/{i:02d}" for i in range(10, 22)]
    assert p.newly_missed[0]["range_m"] == 4.0 + 0.5 * 10
    assert p.newly_missed[0]["yaw_deg"] == 150.0


def test_the_reverse_is_an_improvement_with_exit_0(runs):
    a, b = runs
    result = compare(f"{b}:2.0", f"{a}:2.0", resamples=2000)
    assert result.pairs[0].verdict == "improved" and result.exit_code == 0
    assert result.pairs[0].newly_missed == ()


def test_identical_runs_show_no_change(runs, tmp_path):
    a, _ = runs
    copy = _run(tmp_path / "copy", pd.read_csv(a / "outcomes.csv"),
                pd.read_csv(a / "false_positives.csv"))
    result = compare(str(a), str(copy))
    assert [p.a.rsplit(":", 1)[1] for p in result.pairs] == ["2.0", "variable"]
    for p in result.pairs:
        assert p.verdict == "no significant change" and p.mcnemar.pvalue == 1.0
        fp = p.false_positives_per_frame
        assert (fp.estimate, fp.low, fp.high) == (0.0, 0.0, 0.0)
        assert p.false_positives_per_frame_a == p.false_positives_per_frame_b
    assert result.exit_code == 0


def test_bare_runs_compare_every_method_in_both(runs):
    a, b = runs
    result = compare(str(a), str(b), resamples=1000)
    assert [(p.a, p.b) for p in result.pairs] == [(f"{a}:2.0", f"{b}:2.0"),
                                                 (f"{a}:variable", f"{b}:variable")]
    assert [p.verdict for p in result.pairs] == ["regressed", "no significant change"]
    assert result.exit_code == 1
    # one bare side takes the other's method
    assert [p.b for p in compare(f"{a}:variable", str(b), resamples=500).pairs] == [
        f"{b}:variable"]


def test_two_methods_of_one_run(runs):
    _, b = runs
    result = compare(f"{b}:lindeberg", f"{b}:2.0", resamples=1000)
    (p,) = result.pairs
    assert (p.misses_a, p.misses_b, p.mcnemar.b, p.mcnemar.c) == (0, 14, 14, 0)
    assert p.verdict == "regressed"


def test_more_false_positives_per_frame_is_a_regression(tmp_path):
    hits = {"m": _hits([3])}
    a = _run(tmp_path / "a", _outcomes(hits), _fps({"m": FP}))
    b = _run(tmp_path / "b", _outcomes(hits), _fps({"m": FP + (np.arange(N) % 2)}))
    result = compare(f"{a}:m", f"{b}:m")
    (p,) = result.pairs
    assert (p.false_positives_a, p.false_positives_b) == (48, 72)
    assert p.false_positives_per_frame.estimate == pytest.approx(0.5)
    assert p.false_positives_per_frame.low > 0 and p.mcnemar.pvalue == 1.0
    assert p.verdict == "regressed" and result.exit_code == 1
    assert compare(f"{b}:m", f"{a}:m").pairs[0].verdict == "improved"


def test_fewer_misses_but_more_false_positives_is_a_regression(tmp_path):
    a = _run(tmp_path / "a", _outcomes({"m": _hits(range(12))}), _fps({"m": FP}))
    b = _run(tmp_path / "b", _outcomes({"m": _hits([])}), _fps({"m": FP + 1}))
    (p,) = compare(f"{a}:m", f"{b}:m").pairs
    assert p.mcnemar.c == 12 and p.mcnemar.pvalue < 0.05  # significantly fewer misses
    assert p.verdict == "regressed"


def test_a_small_change_is_not_significant(tmp_path):
    a = _run(tmp_path / "a", _outcomes({"m": _hits([0])}), _fps({"m": FP}))
    b = _run(tmp_path / "b", _outcomes({"m": _hits([0, 5, 9])}), _fps({"m": FP}))
    (p,) = compare(f"{a}:m", f"{b}:m").pairs
    assert p.mcnemar.b == 2 and p.mcnemar.pvalue == 0.5
    assert p.verdict == "no significant change"
    assert len(p.newly_missed) == 2  # reported all the same


def test_several_objects_per_frame_and_frames_without_false_positives():
    hits_a, hits_b = _hits([0], 48), _hits([0, 1, 2, 3], 48)
    oa = _outcomes({"m": hits_a}, per_frame=4)
    ob = _outcomes({"m": hits_b}, per_frame=4)
    fa = _fps({"m": np.zeros(12, int)})
    fb = _fps({"m": np.r_[3, np.zeros(11, int)]})
    p = compare_methods(oa, fa, ob, fb, method_a="m", method_b="m", resamples=2000)
    assert (p.frames, p.objects) == (12, 48)
    # three more misses, all on frame 0: +3/12 per frame
    assert p.misses_per_frame.estimate == pytest.approx(3 / 12)
    assert p.false_positives_per_frame.estimate == pytest.approx(3 / 12)
    assert p.false_positives_per_frame_a.high == 0.0
    assert {r["object_id"] for r in p.newly_missed} == {"2", "3", "4"}


def test_mismatched_scenes_are_refused_in_one_line(runs, tmp_path):
    a, _ = runs
    fewer = _run(tmp_path / "fewer", _outcomes({"2.0": _hits([])}, frames=47),
                 _fps({"2.0": FP[:47]}))
    with pytest.raises(ValueError, match="not the same scenes") as err:
        compare(f"{a}:2.0", f"{fewer}:2.0")
    assert "\n" not in str(err.value) and "1 only in" in str(err.value)
    other_seed = _run(tmp_path / "seed1", _outcomes({"2.0": _hits([])}, seed=1),
                      _fps({"2.0": FP}, seed=1))
    with pytest.raises(ValueError, match="48 only in"):
        compare(f"{a}:2.0", f"{other_seed}:2.0")


def test_unknown_methods_and_missing_tables(runs, tmp_path):
    a, b = runs
    with pytest.raises(ValueError, match=r"method '9\.9' is not in run .*'2\.0', 'variable'"):
        compare(f"{a}:9.9", str(b))
    lonely = _run(tmp_path / "lonely", _outcomes({"x": _hits([])}), _fps({}))
    with pytest.raises(ValueError, match="no method in common"):
        compare(str(a), str(lonely))
    with pytest.raises(FileNotFoundError, match="no run folder"):
        compare(str(tmp_path / "nowhere"), str(a))
    (tmp_path / "half").mkdir()
    for name in ("manifest.json", "results.csv", "outcomes.csv"):
        (tmp_path / "half" / name).write_text((a / name).read_text())
    with pytest.raises(FileNotFoundError, match=r"false_positives\.csv"):
        load_run(tmp_path / "half")


def test_bad_tables_and_options(runs):
    a, _ = runs
    t = load_run(a)
    o, f = t.outcomes, t.false_positives
    with pytest.raises(ValueError, match="lacks columns \\['hit'\\]"):
        compare_methods(o.drop(columns="hit"), f, o, f, method_a="2.0", method_b="2.0")
    with pytest.raises(ValueError, match="appears twice"):
        compare_methods(pd.concat([o, o.iloc[:1]]), f, o, f, method_a="2.0", method_b="2.0")
    stray = f.copy()
    stray.loc[0, "scene_hash"] = "ffffffffffffffff"
    with pytest.raises(ValueError, match="false positives but no objects"):
        compare_methods(o, stray, o, f, method_a="2.0", method_b="2.0")
    with pytest.raises(ValueError, match="alpha"):
        compare_methods(o, f, o, f, method_a="2.0", method_b="2.0", alpha=1.0)
    with pytest.raises(ValueError, match="'hit' must be boolean"):
        compare_methods(o.assign(hit="maybe"), f, o, f, method_a="2.0", method_b="2.0")


def test_results_are_deterministic_and_serialise(runs):
    a, b = runs
    one = compare(str(a), str(b), seed=3, resamples=3000)
    two = compare(str(a), str(b), seed=3, resamples=3000)
    assert one.to_dict() == two.to_dict()
    text = json.dumps(one.to_dict(), allow_nan=False)
    back = json.loads(text)
    assert back["exit_code"] == 1 and back["pairs"][0]["mcnemar"]["newly_missed"] == 12
    assert back["pairs"][0]["change_misses"] == 12
    assert back["pairs"][0]["misses_per_frame"]["resamples"] == 3000
    assert json.loads(one.to_json()) == back
    rate = back["pairs"][0]["miss_rate_b"]
    assert rate["low"] < 14 / 48 < rate["high"]


def test_markdown_names_the_verdicts_and_the_newly_missed(runs):
    a, b = runs
    result = compare(str(a), str(b), resamples=1000)
    assert isinstance(result, Comparison)
    md = result.to_markdown()
    assert "| regressed |" in md and "| no significant change |" in md
    assert "Objects B newly misses" in md and "| toy/10 | 1 | 9.0 |" in md
    assert "B misses no object that A finds." in md  # the variable pair
    assert "2 -> 14" in md and "12 / 0" in md


def _loader(calls: list):
    """Frames of 120 x 160 with one bright bar per object along its axis."""
    def load(scene_hash: str, seed: int):
        calls.append((scene_hash, seed))
        img = np.full((120, 160), 0.1, np.float32)
        f = int(scene_hash, 16)
        u0 = 20 + 3 * f
        img[58:63, u0:u0 + 40] = 0.9
        return img, [{"id": 1, "axis_px": [[u0, 60.0], [u0 + 39, 60.0]]},
                     {"id": 1000, "kind": "clutter"}]
    return load


def test_missed_sheet_crops_around_each_newly_missed_object(runs):
    a, b = runs
    (p,) = compare(f"{a}:2.0", f"{b}:2.0", resamples=500).pairs
    calls: list = []
    sheet = missed_sheet(p, _loader(calls), tile=64, columns=5)
    assert sheet.dtype == np.uint8 and sheet.shape == (3 * 64, 5 * 64, 3)
    assert calls == [(f"{i:016x}", 0) for i in range(10, 22)]
    first = sheet[:64, :64].astype(float)
    # the bar is centred: bright in the middle row, dark at the top-left corner
    assert first[34, 10:54, 0].mean() > 150 and first[45:60, 0:8, 0].mean() < 130
    assert (sheet[128:, 2 * 64:] == 0).all()  # 12 tiles on a 5-wide grid: 3 blank


def test_missed_sheet_edge_cases():
    assert missed_sheet([], _loader([])).shape == (1, 1, 3)
    row = {"scene_hash": "0000000000000000", "seed": 0, "object_id": "7", "scene": "toy/00"}
    with pytest.raises(ValueError, match="object '7' has no record"):
        missed_sheet([row], _loader([]))
    near_edge = [{**row, "object_id": "1"}]

    def load(scene_hash, seed):
        return np.ones((50, 50)), [{"id": 1, "axis_px": [[0, 0], [10, 0]]}]

    tile = missed_sheet(near_edge, load, tile=49, columns=1)
    assert tile.shape == (49, 49, 3)
    assert tile[40:, :10].max() == 0 and tile[40:, 40:].max() > 200  # padded up-left
    with pytest.raises(ValueError, match="left image"):
        missed_sheet(near_edge, lambda h, s: (np.ones(5), []))
