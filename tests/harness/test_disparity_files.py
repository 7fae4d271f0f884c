"""``[pipeline] range_source = "disparity-files"``: an outside matcher's files as the range
of Table 1 and of the holes experiment."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from harness.config import load_experiment
from harness.export import export_experiment
from harness.runner import RunFailed, run_experiment
from rangescale import stereo_match
from scenes import frame_cache
from scenes.formats import MIDDLEBURY

# Thresholds low enough that the frame has candidates to compare.
METHODS = """
[[methods]]
name = "2.0"
sigma = 2.0
high_threshold = 0.03
low_ratio = 0.5

[[methods]]
name = "variable"
sigma = "variable"
high_threshold = 0.03
low_ratio = 0.5
"""


def files_toml(path, name: str, base: str, results, export, extra: str = "") -> str:
    path.write_text(f'include = "{base}"\nname = "{name}"\n{extra}\n[pipeline]\n'
                    f'range_source = "disparity-files"\ndisparity_dir = "{results}"\n'
                    f'export_dir = "{export}"\n')
    return str(path)


@pytest.fixture(scope="module")
def setup(tmp_path_factory, frame_cache_root):
    """One table1 frame exported, and this project's own matcher's disparities on it
    written as an outside matcher's files."""
    root = tmp_path_factory.mktemp("files")
    base = root / "base.toml"
    base.write_text(f'include = "table1-ci"\nname = "base"\n[scenes]\ncount = 1\n{METHODS}')
    export = export_experiment(base, format="middlebury", out=root / "export", workers=1,
                               cache_root=frame_cache_root, quiet=True)
    (entry,) = json.loads((export / "manifest.json").read_text())["frames"]
    frame = frame_cache(frame_cache_root).get(load_experiment(base).scene_specs()[0])
    disp = stereo_match(frame.left, frame.right, 128, window=7)
    results = root / "ours"
    (results / entry["name"]).mkdir(parents=True)
    (results / MIDDLEBURY.result_path(entry["name"])).write_bytes(
        MIDDLEBURY.encode_disparity(np.where(disp.valid, disp.values, np.nan)))
    return {"root": root, "base": base, "export": export, "results": results,
            "entry": entry, "cache": frame_cache_root}


def test_our_own_matchers_files_reproduce_the_stereo_run(setup):
    root, cache = setup["root"], setup["cache"]
    stereo = run_experiment(setup["base"], out=root / "stereo", workers=1, cache_root=cache,
                            quiet=True)
    toml = files_toml(root / "files.toml", "files", "base.toml", setup["results"],
                      setup["export"])
    files = run_experiment(toml, out=root / "from-files", workers=1, cache_root=cache,
                           quiet=True)
    a = pd.read_csv(stereo / "results.csv", dtype={"method": str})
    b = pd.read_csv(files / "results.csv", dtype={"method": str})
    # Everything but the timings, the experiment's name and the range source's name.
    same = [c for c in a.columns if not c.startswith("time_")
            and c not in ("experiment", "range_used")]
    assert len(a) == 2 and a["candidates"].sum() > 0
    pd.testing.assert_frame_equal(a[same], b[same])  # the range is the same, bit for bit
    oa, ob = (pd.read_csv(r / "outcomes.csv", dtype={"method": str}) for r in (stereo, files))
    assert oa["hit"].tolist() == ob["hit"].tolist()
    manifest = json.loads((files / "manifest.json").read_text())
    assert "+files-" in manifest["code"]["plugins"]  # the files' bytes are in the digest


def test_a_missing_or_stale_file_fails_naming_it(setup, tmp_path):
    root, cache, entry = setup["root"], setup["cache"], setup["entry"]
    empty = tmp_path / "empty"
    empty.mkdir()
    toml = files_toml(root / "missing.toml", "missing", "base.toml", empty, setup["export"])
    with pytest.raises(RunFailed, match=f"no disparity file .*{entry['name']}/disp0.pfm"):
        run_experiment(toml, out=tmp_path / "run1", workers=1, cache_root=cache, quiet=True)
    stale = tmp_path / "stale"
    shutil.copytree(setup["export"], stale)
    manifest = json.loads((stale / "manifest.json").read_text())
    manifest["frames"][0]["cache_key"] = "0" * 20
    (stale / "manifest.json").write_text(json.dumps(manifest))
    toml = files_toml(root / "stale.toml", "stale", "base.toml", setup["results"], stale)
    with pytest.raises(RunFailed, match="other renderer code"):
        run_experiment(toml, out=tmp_path / "run2", workers=1, cache_root=cache, quiet=True)
    toml = files_toml(root / "more.toml", "more", "base.toml", setup["results"],
                      setup["export"], extra="[scenes]\ncount = 2\n")
    with pytest.raises(RunFailed, match="is not in the export"):
        run_experiment(toml, out=tmp_path / "run3", workers=1, cache_root=cache, quiet=True)


@pytest.mark.parametrize("pipeline, where, match", [
    ('range_source = "disparity-files"', "[pipeline]", "needs `disparity_dir`"),
    ('range_source = "disparity-files"\ndisparity_dir = "{tmp}"', "[pipeline].export_dir",
     "missing: rendered scenes need the set"),
    ('disparity_dir = "{tmp}"', "[pipeline]", "read only with `range_source`"),
    ('range_source = "disparity-files"\ndisparity_dir = "{tmp}/nope"\nexport_dir = "{tmp}"',
     "[pipeline].disparity_dir", "no folder"),
    ('range_source = "disparity-files"\ndisparity_dir = "{tmp}"\nexport_dir = "{tmp}"',
     "[pipeline].export_dir", "holds no export manifest"),
])
def test_bad_disparity_file_settings_fail_at_load(tmp_path, pipeline, where, match):
    path = tmp_path / "x.toml"
    path.write_text(f'include = "table1-ci"\nname = "x"\n[pipeline]\n'
                    f'{pipeline.format(tmp=tmp_path)}\n')
    with pytest.raises(ValueError, match="x.toml: " + where.replace("[", r"\[").replace(
            "]", r"\]") + ": .*" + match):
        load_experiment(path)


def test_holes_pair_the_outside_matchers_holes_with_ours(setup):
    from harness.reporting import report_run

    root, cache = setup["root"], setup["cache"]
    extra = ('[scenes]\nfamily = "table1"\ncount = 1\n[evaluation]\nhole_models = '
             '["dropout"]\nfractions = [0.0]\nfills = ["nearest", "none"]\n')
    toml = files_toml(root / "holes.toml", "holes-files", "holes-ci", setup["results"],
                      setup["export"], extra=extra)
    run = run_experiment(toml, out=root / "holes", workers=1, cache_root=cache, quiet=True)
    results = pd.read_csv(run / "results.csv")
    assert set(results["model"]) == {"dropout", "matcher", "outside"}
    outcomes = pd.read_csv(run / "outcomes.csv", dtype={"method": str})
    assert set(outcomes["method"]) == {"matcher/nearest", "outside/nearest"}
    table = pd.read_csv(run / "holes_compare.csv").set_index("fill")
    # The outside files are our matcher's own: the same holes, the same outcomes.
    assert table.loc["nearest", "holes_ours"] == table.loc["nearest", "holes_outside"] > 0
    assert table.loc["nearest", "misses_ours"] == table.loc["nearest", "misses_outside"]
    assert table.loc["nearest", "newly_missed"] == table.loc["nearest", "newly_found"] == 0
    assert table.loc["nearest", "mcnemar_p"] == 1
    assert table.loc["nearest", "verdict"] == "no significant change"
    assert np.isnan(table.loc["none", "objects"])  # no recognition without a fill
    text = report_run(run).read_text()
    assert "## The outside matcher's holes against ours, paired" in text
