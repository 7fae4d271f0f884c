"""Choose the coarse stereo stages' slant tests on development data; keeps the record.

Runs ``stereo_match`` over a grid of the slant-test constants of ``rangescale.stereo``
on six rendered table1 frames of development seed 1000 and on the three photo pairs of
the bench with development noise seeds 1000-1002, and writes
``harness/tuning/stereo/grid.csv`` (one row per setting) and ``choice.json``.

The rule: the lowest rendered bad-2 among the settings that keep every photo pair's
coverage within 0.005 of what it is without the slant tests; ties go to the larger
rendered coverage. Evaluation seeds (0-99) are never read.

    .venv/bin/python scripts/tune_stereo.py
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "rangescale")]

from stereo_pairs import photo_pair  # noqa: E402

from rangescale import stereo, stereo_match  # noqa: E402
from scenes import frame_cache  # noqa: E402
from scenes.families import family_specs  # noqa: E402

OUT = ROOT / "harness" / "tuning" / "stereo"
PHOTOS = (("camera", "astronaut", 1000), ("coffee", "chelsea", 1001),
          ("astronaut", "rocket", 1002))
GRID = {"bias": (math.inf, 1.0, 0.5, 0.25), "border_slant": (math.inf, 2.0, 1.0),
        "slope_windows": (2, 4, 8)}


def _score(values, gt, gv) -> tuple[int, int, int]:
    both = np.isfinite(values) & gv
    return int(np.count_nonzero(both & (np.abs(values - gt) > 2))), int(both.sum()), \
        int(gv.sum())


def main() -> None:
    frames = [frame_cache().get(s) for s in family_specs("table1", 6, seed=1000)]
    photos = [photo_pair(bg, fg, seed=seed) for bg, fg, seed in PHOTOS]
    rows = []
    for bias, border, windows in itertools.product(*GRID.values()):
        stereo._COARSE_BIAS, stereo._COARSE_BORDER_SLANT = bias, border
        stereo._SLOPE_WINDOWS = windows
        bad = valid = truth = 0
        for fr in frames:
            b, v, t = _score(stereo_match(fr.left, fr.right, 128).values, fr.disparity,
                             fr.valid)
            bad, valid, truth = bad + b, valid + v, truth + t
        row = {"bias": bias, "border_slant": border, "slope_windows": windows,
               "rendered_bad2": bad / valid, "rendered_coverage": valid / truth}
        for (bg, fg, _), (left, right, gt, visible) in zip(PHOTOS, photos, strict=True):
            _, v, t = _score(stereo_match(left, right, 64).values, gt, visible)
            row[f"coverage_{bg}+{fg}"] = v / t
        rows.append(row)
        print(row, flush=True)
    grid = pd.DataFrame(rows)
    cover = [c for c in grid if c.startswith("coverage_")]
    # Without slant tests the slope extent does not matter: one reference row.
    ref = grid[(grid.bias == math.inf) & (grid.border_slant == math.inf)].iloc[0]
    keeps = (grid[cover] >= ref[cover] - 0.005).all(axis=1)
    pick = grid[keeps].sort_values(["rendered_bad2", "rendered_coverage"],
                                   ascending=[True, False]).iloc[0]
    OUT.mkdir(parents=True, exist_ok=True)
    grid.to_csv(OUT / "grid.csv", index=False, float_format="%.6g")
    choice = {"rule": __doc__.split("The rule: ")[1].split(" Evaluation")[0].replace(
        "\n", " "), "chosen": {k: float(pick[k]) for k in GRID},
        "rendered_bad2": float(pick.rendered_bad2),
        "rendered_coverage": float(pick.rendered_coverage),
        "reference_without_slant_tests": {k: float(ref[k]) for k in
                                          ["rendered_bad2", "rendered_coverage", *cover]}}
    (OUT / "choice.json").write_text(json.dumps(choice, indent=1) + "\n")
    print(json.dumps(choice, indent=1))


if __name__ == "__main__":
    main()
