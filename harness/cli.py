"""The ``harness`` command line.

Every subcommand returns an exit code; bad input (``ValueError``/``TypeError``), missing
files and the file system's refusals (read-only, full, a file-size limit) become one line
on stderr and exit 2, never a traceback. A closed standard output (``| head``) does not
change the exit code.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
from collections.abc import Sequence


def _cmd_doctor(args: argparse.Namespace) -> int:
    from harness.doctor import doctor

    return doctor()


def _cmd_render(args: argparse.Namespace) -> int:
    from pathlib import Path

    import cv2

    from harness.executor import run_tasks
    from harness.tasks import render_frame
    from reports.sheets import contact_sheet
    from scenes import frame_cache
    from scenes.families import family_specs
    from scenes.frame import load_frame
    from scenes.store import atomic_write_bytes, check_root

    specs = family_specs(args.family, args.count, args.seed)
    cache = frame_cache(check_root(args.cache))
    if args.out is not None and not args.out.strip():
        raise ValueError("`--out` must name a folder, got an empty string")
    out = Path(args.out or f"runs/render-{args.family}-s{args.seed}")
    if out.exists() and not out.is_dir():
        raise ValueError(f"`--out` {str(out)!r} is an existing file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(s.to_dict(), str(cache.root)) for s in specs]
    failed = 0
    paths: dict[int, str] = {}
    for i, path, err in run_tasks(render_frame, jobs, workers=args.workers, desc="render",
                                  quiet=args.quiet):
        if err:
            failed += 1
            print(f"harness render: frame {i} failed: {err.line()}", file=sys.stderr)
        else:
            paths[i] = path
    rows = []
    for i in sorted(paths):
        name = (specs[i].name or f"{args.family}/{i:02d}").replace("/", "-")
        for suffix in (".npz", ".json"):  # copies go through the same safe writes
            atomic_write_bytes(out / f"{name}{suffix}", Path(paths[i] + suffix).read_bytes(),
                               inside=out)
        frame = load_frame(paths[i])
        rows.append({"left": frame.left, "depth": frame.depth, "edges": frame.edges,
                     "label": specs[i].name or name})
    _, png = cv2.imencode(".png", contact_sheet(rows))
    atomic_write_bytes(out / "contact_sheet.png", png.tobytes(), inside=out)
    print(f"{len(paths)} frames in {out} (contact sheet: {out / 'contact_sheet.png'})")
    return 1 if failed else 0


def _cmd_run(args: argparse.Namespace) -> int:
    from harness.config import parse_seeds
    from harness.runner import RunFailed, RunInterrupted, exit_code, run_experiment

    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    try:
        run_dir = run_experiment(args.experiment, seed=args.seed, seeds=seeds, out=args.out,
                                 workers=args.workers, dask=args.dask, cache_root=args.cache,
                                 quiet=args.quiet, force=args.force,
                                 time_limit=args.time_limit)
    except (RunFailed, RunInterrupted) as exc:
        print(f"harness run: {exc}", file=sys.stderr)
        return exit_code(exc)
    except OSError as exc:  # the disk filled or refused mid-run: what finished is kept
        print(f"harness run: error: {_os_error(exc)}; finished tasks are kept: free the "
              "space (or fix the folder) and run the same command again to resume",
              file=sys.stderr)
        return 2
    print(f"results: {run_dir / 'results.csv'}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from harness.config import parse_seeds
    from harness.export import ExportFailed, export_experiment

    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    try:
        out = export_experiment(args.experiment, format=args.format, out=args.out,
                                seed=args.seed, seeds=seeds, workers=args.workers,
                                dask=args.dask, cache_root=args.cache, quiet=args.quiet,
                                force=args.force)
    except ExportFailed as exc:
        print(f"harness export: {exc}", file=sys.stderr)
        return 1
    print(f"exported: {out} (manifest: {out / 'manifest.json'})")
    return 0


def _cmd_score_disparity(args: argparse.Namespace) -> int:
    from pathlib import Path

    from harness.disparity_scores import score_folder
    from scenes.store import atomic_write_text

    bands = None
    if args.bands is not None:
        try:
            bands = tuple(float(b) for b in args.bands.split(","))
        except ValueError:
            raise ValueError(f"`--bands` must be comma-separated numbers such as 4,10,20, "
                             f"got {args.bands!r}") from None
    report = score_folder(args.results, args.truth, bands=bands,
                          interpolate=args.interpolate)
    text = report.to_markdown()
    print(text)
    if args.json:
        import json

        atomic_write_text(args.json, json.dumps(report.to_dict(), indent=1) + "\n")
    if args.out:
        out = Path(args.out)
        atomic_write_text(out / "scores.md", text)
        atomic_write_text(out / "scores.csv", report.frames.to_csv(index=False))
        atomic_write_text(out / "pooled.csv", report.pooled.to_csv(index=False))
        atomic_write_text(out / "bands.csv", report.by_band.to_csv(index=False))
        atomic_write_text(out / "objects.csv", report.objects.to_csv(index=False))
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from harness.tune import TuneFailed, tune
    from scenes.store import check_root

    check_root(args.cache)

    out = args.out
    if out is None:
        from pathlib import Path

        out = Path("runs") / f"tune-{Path(args.experiment).stem}"
    try:
        record = tune(args.experiment, args.grid, seeds=args.seeds, out=out,
                      frames=args.frames, workers=args.workers, cache_root=args.cache,
                      quiet=args.quiet, write=args.write)
    except TuneFailed as exc:
        print(f"harness tune: {exc}", file=sys.stderr)
        return 1
    choice = record["choice"]
    print(f"chose size_fraction {choice['size_fraction']}, cues {choice['cues']}; rules "
          f"(misses/false positives within {record['fp_budget_per_frame']:g} per frame): "
          + ", ".join(f"{k} {v['rule_label']} ({v['false_negatives']}/"
                      f"{v['false_positives']}{'' if v['within_budget'] else ', over'})"
                      for k, v in choice["methods"].items()))
    print(f"record: {out}/choice.json")
    if args.write:
        print(f"experiment written: {args.write}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from harness.reporting import report_run

    path = report_run(args.run_dir)
    print(f"report: {path}")
    return 0


def _cmd_cache(args: argparse.Namespace) -> int:
    from scenes import frame_cache
    from scenes.store import check_root

    writes = args.action == "clear" or args.remove
    cache = frame_cache(check_root(args.cache, write=writes))
    if args.action == "info":
        for k, v in cache.info().items():
            print(f"{k:<20}{v}")
        return 0
    if args.action == "clear":
        print(f"removed {cache.clear()} entries from {cache.root}")
        return 0
    statuses = cache.verify(remove=args.remove)
    for run in args.run or ():
        statuses += _verify_run(run, remove=args.remove)
    bad = [s for s in statuses if not s.ok]
    for s in statuses:
        if not s.ok or s.reason:
            print(f"{s.kind:<6}{s.key}  {'bad' if not s.ok else 'ok'}  {s.reason}")
    kinds = [sum(s.kind == k for s in statuses) for k in ("frame", "array")]
    tasks = len(statuses) - sum(kinds)
    action = " (removed)" if args.remove and bad else ""
    print(f"{kinds[0]} frames, {kinds[1]} arrays, " + (f"{tasks} task files, " if args.run
                                                       else "") + f"{len(bad)} unsound{action}")
    # Exit 1 whenever damage was found, removed or not: a CI cache step should see it.
    return 1 if bad else 0


def _verify_run(folder: str, *, remove: bool) -> list:
    """The task files of a run folder (``tasks/``) or the frame records of a tuning
    folder (``frames/``), each proved against its checksum and its name."""
    import json
    from pathlib import Path

    from harness.runner import task_file_problem
    from scenes.cache import EntryStatus
    from scenes.store import unseal

    root = Path(folder)
    if not root.is_dir():
        raise ValueError(f"`--run` {folder!r} is not a folder")

    def tune_problem(path: Path) -> str | None:
        try:
            data = unseal(json.loads(path.read_bytes()), source=str(path))
        except (OSError, ValueError) as exc:
            return str(exc).splitlines()[0]
        return None if data.get("scene") == path.stem else "holds another frame's record"

    out = []
    for sub, kind, problem_of in (("tasks", "task", task_file_problem),
                                  ("frames", "tune", tune_problem)):
        for path in sorted((root / sub).glob("*.json")):
            problem = problem_of(path)
            out.append(EntryStatus(f"{root.name}/{sub}/{path.stem}", problem is None,
                                   problem or "", kind=kind))
            if problem and remove:
                path.unlink(missing_ok=True)
    if not out:
        raise ValueError(f"`--run` {folder!r} holds no task files (tasks/) or tuning "
                         "records (frames/)")
    return out


def _cmd_check(args: argparse.Namespace) -> int:
    import json

    from harness.check import make_baseline

    if args.write:
        try:
            tol = json.loads(args.tolerance)
        except ValueError as exc:
            raise ValueError(f"`--tolerance` must be JSON like '{{\"false_negatives\": 1}}', "
                             f"got {args.tolerance!r} ({exc})") from None
        baseline = make_baseline(args.run_dir, tol)
        from scenes.store import atomic_write_text

        atomic_write_text(args.baseline, json.dumps(baseline, indent=1, sort_keys=True) + "\n",
                          follow_symlinks=True)
        print(f"baseline written: {args.baseline}")
        return 0
    from harness.check import check_exit_code

    return check_exit_code(args.run_dir, args.baseline)


def _frame_loader(run_dir: str):
    """``load(scene_hash, seed) -> (left, records)`` from a run's task files and the frame
    cache it used (for the sheet of newly missed objects)."""
    import json

    from harness.compare import parse_ref
    from scenes import frame_cache
    from scenes.spec import SceneSpec

    run = parse_ref(run_dir).run
    root = json.loads((run / "manifest.json").read_text()).get("frame_cache")
    cache = frame_cache(root)

    def load(scene_hash: str, seed: int):
        from harness.runfolder import read_task_file

        data = read_task_file(run / "tasks" / f"{scene_hash}.json")
        frame = cache.load(SceneSpec.from_dict(data["spec"]))
        if frame is None:
            raise FileNotFoundError(f"frame {data['scene']} is not in the cache at {cache.root}")
        return frame.left, frame.records

    return load


def _cmd_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    import cv2

    from harness.compare import compare, missed_sheet
    from scenes.store import atomic_write_bytes, atomic_write_text

    result = compare(args.a, args.b, alpha=args.alpha, resamples=args.resamples,
                     seed=args.seed, allow_partial=args.allow_partial)
    print(result.to_markdown())
    if args.json:
        atomic_write_text(args.json, result.to_json() + "\n", follow_symlinks=True)
    if args.sheet:
        missed = [row for pair in result.pairs for row in pair.newly_missed]
        if missed:
            sheet = missed_sheet(missed, _frame_loader(args.b))
            atomic_write_bytes(args.sheet, cv2.imencode(".png", sheet)[1].tobytes(),
                               follow_symlinks=True)
            print(f"sheet of {len(missed)} newly missed objects: {Path(args.sheet)}")
    if args.html:
        from harness.compare import parse_ref
        from reports.html import comparison_html, run_crops

        crops = run_crops(parse_ref(args.b).run)
        atomic_write_text(args.html, comparison_html(result.to_dict(), crops=crops),
                          follow_symlinks=True)
    return result.exit_code


def _cmd_fingerprint(args: argparse.Namespace) -> int:
    import json

    from harness import stages as st

    theirs = st.read(args.diff) if args.diff else None
    mine = st.stage_fingerprints()
    if args.write:
        from scenes.store import atomic_write_text

        atomic_write_text(args.write, json.dumps(st.document(mine), indent=1) + "\n")
        print(f"stage fingerprints written: {args.write}")
    if theirs is None:
        if not args.write:
            print(json.dumps(st.document(mine), indent=1))
        return 0
    line = st.first_difference(mine, theirs)
    print(f"every stage is identical to {args.diff}" if line is None else line)
    return 0 if line is None else 1


class _PipeSafe(io.TextIOBase):
    """Standard output that goes quiet when its reader has gone (``harness compare |
    head``): the command still writes its files and keeps its exit code, instead of a
    BrokenPipeError that a CI job would read as exit 1."""

    def __init__(self, real):
        self.real = real

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        try:
            self.real.write(text)
        except BrokenPipeError:
            self._quiet()
        return len(text)

    def flush(self) -> None:
        try:
            self.real.flush()
        except BrokenPipeError:
            self._quiet()

    def _quiet(self) -> None:
        # Later writes and the interpreter's last flush go to /dev/null, not the pipe.
        try:
            fd = self.real.fileno()
        except (AttributeError, OSError, ValueError):
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors as one line (no usage block) and exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="harness",
        description="Range-guided adaptive-scale detection: render, run, report, check.",
    )
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error instead of one line")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    p = sub.add_parser("doctor", help="check that off-screen rendering works here")
    p.set_defaults(func=_cmd_doctor)

    p = sub.add_parser("render", help="render a scene family's frames and a contact sheet")
    p.add_argument("family", help="scene family (table1, ordnance, dotplane, rockfield)")
    p.add_argument("--count", type=int, default=None, help="number of frames")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="output folder (default runs/render-...)")
    p.add_argument("--workers", type=int, default=None, help="worker processes")
    p.add_argument("--cache", default=None, help="frame cache folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("run", help="run an experiment (table1, table1-ci, ... or a .toml)")
    p.add_argument("experiment")
    seed = p.add_mutually_exclusive_group()
    seed.add_argument("--seed", type=int, default=None, help="scene seed (default: the file's)")
    seed.add_argument("--seeds", default=None, metavar="LIST",
                      help="several scene seeds into one run folder: 0-9, 0,3,5 or 0-4,10")
    p.add_argument("--force", action="store_true",
                   help="replace a run folder that holds another config's run")
    p.add_argument("--workers", type=int, default=None, help="local worker processes")
    p.add_argument("--time-limit", type=float, default=600.0, metavar="SECONDS",
                   help="seconds each plug-in call may take per frame before it is that "
                        "method's failure (default 600)")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--out", default=None, help="run folder (default runs/NAME-sSEED)")
    p.add_argument("--cache", default=None, help="frame cache folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("export", help="an experiment's frames in the Middlebury 2014 or KITTI "
                                      "2015 layout, for outside matchers")
    p.add_argument("experiment", help="experiment (a shipped name or a .toml)")
    p.add_argument("--format", required=True, choices=("middlebury", "kitti"),
                   help="the layout")
    p.add_argument("--out", required=True, metavar="DIR", help="the set's folder")
    seed = p.add_mutually_exclusive_group()
    seed.add_argument("--seed", type=int, default=None, help="scene seed (default: the file's)")
    seed.add_argument("--seeds", default=None, metavar="LIST",
                      help="several scene seeds: 0-9, 0,3,5 or 0-4,10")
    p.add_argument("--force", action="store_true",
                   help="replace a folder that holds another export")
    p.add_argument("--workers", type=int, default=None, help="local worker processes")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--cache", default=None, help="frame cache folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("score-disparity", help="score a folder of disparities (PFM or KITTI "
                                               "PNG) against an exported set")
    p.add_argument("results", help="the matcher's disparities, named as the layout names "
                                   "results (NAME/disp0.pfm, disp_0/NNNNNN_10.png)")
    p.add_argument("--truth", required=True, metavar="DIR",
                   help="the exported set (or a Middlebury 2014 / KITTI 2015 folder)")
    p.add_argument("--bands", default=None, metavar="EDGES",
                   help="range band edges in metres, e.g. 4,10,20,30 (default: the export's)")
    p.add_argument("--interpolate", action="store_true",
                   help="fill holes by KITTI's background interpolation before scoring")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the scores as JSON")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write scores.md, scores.csv (per frame), pooled.csv, bands.csv "
                        "and objects.csv")
    p.set_defaults(func=_cmd_score_disparity)

    p = sub.add_parser("tune", help="grid search of size_fraction, threshold rules and cue "
                                    "tolerances on development seeds (1000-1999) only")
    p.add_argument("experiment", help="recognition experiment (a shipped name or a .toml)")
    p.add_argument("--grid", required=True, metavar="GRID.toml", help="the grid file")
    p.add_argument("--seeds", required=True, metavar="LIST",
                   help="development seeds, e.g. 1000-1003; others are refused")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="record folder (default runs/tune-NAME)")
    p.add_argument("--write", default=None, metavar="FILE",
                   help="also write the experiment with the chosen values")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="only the first N frames of each seed (a smoke run)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes")
    p.add_argument("--cache", default=None, help="frame cache folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser("report", help="tables, figures and report.md of a run (reads only "
                                      "the run folder)")
    p.add_argument("run_dir")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("cache", help="the frame cache: info, verify (prove every entry), clear")
    p.add_argument("action", choices=("info", "verify", "clear"))
    p.add_argument("--cache", default=None, help="frame cache folder")
    p.add_argument("--remove", action="store_true", help="with verify: delete bad entries")
    p.add_argument("--run", action="append", metavar="DIR",
                   help="with verify: also the task files of this run folder (or the "
                        "frame records of a tuning folder); repeatable")
    p.set_defaults(func=_cmd_cache)

    p = sub.add_parser("check", help="compare a run with a baseline; exit 1 on any change "
                                     "beyond tolerance, 2 on invalid input")
    p.add_argument("run_dir")
    p.add_argument("--baseline", required=True, help="baseline JSON file")
    p.add_argument("--write", action="store_true", help="write the baseline from this run")
    p.add_argument("--tolerance", default='{"false_negatives": 1, "false_positives": 2}',
                   help="with --write: JSON of per-metric tolerances")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("fingerprint", help="exact hashes of each stage on fixed inputs; "
                                           "--diff FILE names the first that differs")
    p.add_argument("--diff", default=None, metavar="FILE",
                   help="compare with a fingerprint file (harness/baselines/stages.json is "
                        "this checkout's); exit 1 when a stage differs")
    p.add_argument("--write", default=None, metavar="FILE", help="write the fingerprints")
    p.set_defaults(func=_cmd_fingerprint)

    p = sub.add_parser("compare", help="paired statistics of B against A (RUN or RUN:METHOD);"
                                       " exit 1 when B is significantly worse")
    p.add_argument("a", help="reference: RUN or RUN:METHOD")
    p.add_argument("b", help="candidate: RUN or RUN:METHOD")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level")
    p.add_argument("--resamples", type=int, default=10000, help="bootstrap resamples")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the result as JSON")
    p.add_argument("--sheet", default=None, metavar="PNG",
                   help="a sheet of crops around the objects B newly misses")
    p.add_argument("--html", default=None, metavar="FILE", help="a self-contained HTML page")
    p.add_argument("--allow-partial", action="store_true",
                   help="compare a run that did not finish (refused otherwise, exit 2); "
                        "the outputs then say which side is partial")
    p.set_defaults(func=_cmd_compare)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``harness`` console script; returns the exit code.

    User errors are one line on stderr and exit 2 (``--debug`` shows the traceback).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    out = _PipeSafe(sys.stdout)
    try:
        with contextlib.redirect_stdout(out):
            code = int(args.func(args))
        out.flush()
        return code
    except (ValueError, TypeError, FileNotFoundError, KeyError, LookupError,
            IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        if args.debug:
            raise
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        text = str(message).splitlines()[0] if str(message) else type(exc).__name__
        print(f"harness {args.command}: error: {text}", file=sys.stderr)
        return 2
    except OSError as exc:  # a read-only or full disk, a file-size limit, ...
        if args.debug:
            raise
        print(f"harness {args.command}: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"harness {args.command}: interrupted; finished work is kept", file=sys.stderr)
        return 130


def _os_error(exc: OSError) -> str:
    """One line for an error of the file system: what failed, on which file, and why."""
    where = f" {exc.filename!r}" if exc.filename else ""
    why = exc.strerror or str(exc) or type(exc).__name__
    return f"cannot write or read{where}: {why}".splitlines()[0]


if __name__ == "__main__":
    sys.exit(main())
