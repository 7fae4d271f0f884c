"""Choose the default table1 scenes' clutter level on development seeds; keeps the record.

The paper's Table 1 has its constant-scale rows in one regime: 11-13 misses of 48 (23-27 %)
at 14-28 false positives (0.3-0.6 per frame). The Table 1 scenes should put a
reasonable detector in that regime, so that what the table compares is scale, not a
scene so cluttered that every method loses almost everything (the previous default,
``k`` = 0.05, left every method 67-88 % of misses) or so bare that nothing is hard.

For each clutter level ``k`` of the grid (the Golombek-Rapp rock-covered fraction, which
also sets the density of the distractors), the constant-scale methods 1.0, 2.0 and 4.0
are tuned by ``harness tune``'s own search (fewest misses within 0.6 false positives per
frame, over absolute thresholds and low ratios, the cues fixed at table1's) on the table1
frames of development seeds 1000-1001 (96 frames). A row is in the paper's regime when its tuned
point misses 15-35 % of the items with 0.3-0.9 false positives per frame (the issue's
reading of the paper: 11-13 of 48 missed, 14-28 false positives). The level chosen puts
the most rows in the regime; ties go to the in-regime rows' mean miss rate nearest the
paper's 25 %, then to more clutter. The record is ``harness/tuning/scenes/``
(``grid.csv``: every level, method and count; ``choice.json``, which also says how the
first rule went). Evaluation seeds (0-99) are never read.

The first rule written (the three miss rates all in 15-35 %, else the mean nearest 25 %)
ignored the regime's false-positive bound, and since sigma 4.0 misses 40-54 % at every
level (it blurs together the sides of items beyond about 20 m, whatever the clutter) it
fell back to a mean that the cleanest scene always wins: it chose the grid's lowest
level, bare ground with 0.1-0.3 false positives per frame, below the paper's. The rule
above is the one used; ``choice.json`` records both outcomes.

    .venv/bin/python scripts/calibrate_scenes.py [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pandas as pd  # noqa: E402

from harness import tune as T  # noqa: E402
from harness.config import read_experiment_dict  # noqa: E402
from scenes.fingerprint import code_fingerprint  # noqa: E402
from scenes.store import atomic_write_text  # noqa: E402

OUT = ROOT / "harness" / "tuning" / "scenes"
LEVELS = (0.0, 0.005, 0.01, 0.02, 0.03, 0.04, 0.05)
SEEDS = "1000-1001"
METHODS = ("1.0", "2.0", "4.0")
REGIME = (0.15, 0.35)
FP_REGIME = (0.3, 0.9)
TARGET = 0.25
GRID = """\
# The calibration grid: thresholds for the constant-scale rows; the cues are table1's.
fp_budget = 0.6
high_threshold = [0.02, 0.025, 0.03, 0.035, 0.04, 0.045, 0.05, 0.06, 0.07, 0.08]
low_ratio = [0.3, 0.5]
"""


def _experiment(level: float, folder: Path) -> Path:
    data = json.loads(json.dumps(read_experiment_dict("table1")))
    data["name"] = f"calibrate-k{level:g}"
    data["scenes"]["clutter"] = level
    data["methods"] = [m for m in data["methods"] if m["name"] in METHODS]
    path = folder / f"calibrate-k{level:g}.toml"
    path.write_text(T.dumps_toml(data))
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        grid = folder / "calibrate.grid.toml"
        grid.write_text(GRID)
        for level in LEVELS:
            record = T.tune(_experiment(level, folder), grid, seeds=SEEDS,
                            out=ROOT / "runs" / "calibrate-scenes" / f"k{level:g}",
                            workers=args.workers,
                            quiet=True)
            for name, pick in record["choice"]["methods"].items():
                rows.append({"clutter": level, "method": name, "rule": pick["rule_label"],
                             "false_negatives": pick["false_negatives"],
                             "false_positives": pick["false_positives"],
                             "objects": record["objects"], "frames": record["frames"],
                             "within_budget": pick["within_budget"]})
            print(f"k = {level:g}: " + ", ".join(
                f"{r['method']} {r['false_negatives']}/{r['objects']} misses, "
                f"{r['false_positives']} fp" for r in rows if r["clutter"] == level),
                flush=True)
    table = pd.DataFrame(rows)
    table["miss_rate"] = table["false_negatives"] / table["objects"]
    table["fp_per_frame"] = table["false_positives"] / table["frames"]
    table["in_regime"] = (table["miss_rate"].between(*REGIME)
                          & table["fp_per_frame"].between(*FP_REGIME))
    per = table.groupby("clutter").apply(lambda g: pd.Series({
        "rows_in_regime": int(g["in_regime"].sum()),
        "mean_miss_in_regime": (float(g.loc[g["in_regime"], "miss_rate"].mean())
                                if g["in_regime"].any() else float("nan")),
        "mean_miss": float(g["miss_rate"].mean())}), include_groups=False)
    gap = (per["mean_miss_in_regime"] - TARGET).abs().fillna(1.0)
    order = sorted(per.index, key=lambda k: (-per.loc[k, "rows_in_regime"], gap[k], -k))
    chosen = float(order[0])
    # The first rule, for the record: all three miss rates in 15-35 %, else the mean
    # nearest 25 % (it ignored the false-positive bound).
    rates = table.groupby("clutter")["miss_rate"]
    lo, hi = rates.min(), rates.max()
    inside = per.index[(lo >= REGIME[0]) & (hi <= REGIME[1])]
    pool = list(inside) or list(per.index)
    first = float(min(pool, key=lambda k: (abs(per.loc[k, "mean_miss"] - TARGET), -k)))
    code = code_fingerprint()
    OUT.mkdir(parents=True, exist_ok=True)
    atomic_write_text(OUT / "grid.csv", table.to_csv(index=False))
    atomic_write_text(OUT / "choice.json", json.dumps({
        "chosen_clutter": chosen,
        "rule": ("the most constant-scale rows (1.0, 2.0, 4.0 at their tuned points, <= 0.6 "
                 "false positives per frame) in the paper's regime: 15-35 % misses and "
                 "0.3-0.9 false positives per frame; ties: the in-regime rows' mean miss "
                 "rate nearest 25 %, then more clutter"),
        "first_rule": ("all three miss rates in 15-35 %, else the mean miss rate nearest "
                       "25 % (ignores the false-positive bound)"),
        "first_rule_choice": first,
        "levels": list(LEVELS), "seeds": SEEDS, "methods": list(METHODS),
        "grid": GRID,  # a level with no row in the regime has no mean (null, valid JSON)
        "per_level": [{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()}
                      for r in per.reset_index().to_dict("records")],
        "git_revision": code["git_revision"], "code_digest": code["digest"],
        "uncommitted_changes": code["uncommitted_changes"]}, indent=1, allow_nan=False) + "\n")
    print(per.to_string())
    print(f"chosen clutter k = {chosen:g} (the first rule's: {first:g}; record: "
          f"{OUT / 'choice.json'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
