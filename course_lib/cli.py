"""Command line: ``python -m course_lib {reproduce,release,grade,bench,build-kernel} ...``."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys


def _reproduce(args: argparse.Namespace) -> int:
    from course_lib import reproduce
    from course_lib.core import paths

    try:
        sections = reproduce.resolve(args.target)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    if args.also_arithmetic and args.seeds is None:
        print("--also-arithmetic adds draws to a sweep: give --seeds too", file=sys.stderr)
        return 2
    if args.address is not None and args.seeds is None:
        print(
            "--address joins a Ray cluster for a sweep: give --seeds too (e.g. --seeds 0-4),"
            " or leave --address out to run here",
            file=sys.stderr,
        )
        return 2
    if args.update_artifacts:
        try:
            paths.committed_data()  # an installed course: refused before anything runs
        except paths.CheckoutNotFound as exc:
            print(exc, file=sys.stderr)
            return 2
    if args.seeds is not None:
        return _sweep(args)
    if len(sections) > 1:
        return _sections(args)
    if args.ray_cpus is not None:
        print("--ray-cpus is for a run of several sections or seeds (Ray)", file=sys.stderr)
        return 2
    _one_section_threads()
    results = reproduce.run(
        args.target, seed=args.seed, root=args.out, update_artifacts=args.update_artifacts
    )
    if args.json:
        print(reproduce.dumps(results))
    return 0


def _also_arithmetic(items: list[str]) -> dict[str, list[int]]:
    """``["generic:0-4"]`` → {"generic": [0, 1, 2, 3, 4]} (--also-arithmetic NAME:SEEDS)."""
    from course_lib.core import arithmetic
    from course_lib.reproduce import sweep

    out: dict[str, list[int]] = {}
    for item in items:
        name, sep, seeds = item.partition(":")
        if not sep:
            raise ValueError(
                f"--also-arithmetic: expected NAME:SEEDS (e.g. generic:0-4), got {item!r}"
            )
        arithmetic.env(name)
        if name in out:
            raise ValueError(f"--also-arithmetic: {name!r} is given twice")
        out[name] = sweep.parse_seeds(seeds)
    return out


def _one_section_threads() -> None:
    """A section run alone takes the cores that are free (``parallel.free_cores``) for its torch
    threads and worker pools, as a sweep's Ray task takes its share; a section that sets its
    own count (lr-src's protocol) still does."""
    from course_lib.core import parallel
    from course_lib.core import threads as torch_threads

    threads = parallel.free_cores()
    torch_threads.set_count(threads)
    os.environ.setdefault(parallel.ENV, str(threads))


def _sections(args: argparse.Namespace) -> int:
    """``reproduce all`` at one seed: its sections side by side on a local Ray (sweep's tasks)."""
    from course_lib import reproduce
    from course_lib.core import paths
    from course_lib.reproduce import sweep

    root = paths.reports(args.out).resolve()
    try:
        results = sweep.run_sections(
            args.target, [args.seed], lambda _: root, ray_cpus=args.ray_cpus,
            update_artifacts=args.update_artifacts,
        )  # fmt: skip
    except ValueError as exc:  # a bad --ray-cpus, refused before Ray starts
        print(exc, file=sys.stderr)
        return 2
    for r in results:
        if not r.ok:
            print(f"{r.section} failed (log: {root / f'log-{r.section}.txt'}):\n{r.error}",
                  file=sys.stderr)  # fmt: skip
    if args.json:
        print(reproduce.dumps({r.section: r.figures or {} for r in results if r.ok}))
    return 0 if all(r.ok for r in results) else 1


def _sweep(args: argparse.Namespace) -> int:
    """``reproduce TARGET --seeds 0-4``: one Ray task per section and seed, then the aggregate."""
    from course_lib.core import paths
    from course_lib.reproduce import sweep

    try:
        seeds = sweep.parse_seeds(args.seeds)
        also = _also_arithmetic(args.also_arithmetic or [])
        sweep.draws(seeds, also)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    out = paths.reports(args.out) / f"sweep-{args.target}"
    try:
        agg = sweep.sweep(
            args.target, seeds, out, address=args.address, ray_cpus=args.ray_cpus, also=also
        )
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    if args.update_artifacts:
        print(f"   wrote {sweep.update_summary(agg)}", file=sys.stderr)
    if args.json:
        print(json.dumps(agg, indent=2))
    return 1 if agg["failed"] else 0


def _release(args: argparse.Namespace) -> int:
    from course_lib.core import paths
    from course_lib.course import release

    try:
        if args.check:
            bad = release.stale(args.solutions, args.notebooks)
            if bad:
                print(
                    "stale (run `python -m course_lib release`):", *bad, sep="\n  ", file=sys.stderr
                )
                return 1
            print("notebooks/ is up to date with solutions/")
            return 0
        changed = release.release(args.solutions, args.notebooks)
    except (ValueError, paths.CheckoutNotFound) as exc:
        print(f"release: {exc}", file=sys.stderr)
        return 2
    for path in changed:
        print(f"wrote {path}")
    print(f"{len(changed)} file(s) changed")
    return 0


def _grade(args: argparse.Namespace) -> int:
    from course_lib.core import paths
    from course_lib.course import batch_grade

    try:
        rows = batch_grade.grade_folder(
            args.submissions,
            solutions=args.solutions,
            out=args.out,
            notebook_timeout=args.notebook_timeout,
            case_timeout=args.case_timeout,
            cell_timeout=args.cell_timeout,
        )
    except (ValueError, paths.CheckoutNotFound) as exc:
        print(f"grade: {exc}", file=sys.stderr)
        return 2
    print(batch_grade.summary(rows))
    print(f"wrote {args.out}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from course_lib.course import bench

    try:
        figures = bench.run(args.only)
    except ValueError as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for key, value in figures.items():
            print(f"{key:40s} {value:12.4g}")
    return 0


def _build_kernel(args: argparse.Namespace) -> int:
    import shutil

    from course_lib.core import fused_rprop

    targets = list(fused_rprop.TARGETS) if args.target == "all" else [args.target]
    status = 0
    for target in targets:
        try:
            path = fused_rprop.build(target)
        except fused_rprop.BuildError as exc:
            print(f"build-kernel: {exc}; NFQ fits will use torch operations", file=sys.stderr)
            status = 1
            continue
        info = fused_rprop.info(fused_rprop.load(path))
        print(f"fused NFQ kernel ({target}): {path}")
        print("  {compiler}; {flags}; {target}".format(**info))
        if not path.is_relative_to(fused_rprop.cache_dir()):  # no cache: nothing to keep
            shutil.rmtree(path.parent, ignore_errors=True)
            status = 1
    return status


def _seed(text: str) -> int:
    """argparse type of ``--seed``: an integer ≥ 0 (numpy's SeedSequence refuses negatives)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer ≥ 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer ≥ 0, got {value}")
    return value


def _seconds(text: str) -> float:
    """argparse type of a time limit: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return value


def _readme(args: argparse.Namespace) -> int:
    from course_lib.core import paths
    from course_lib.course import readme_figures

    try:
        fresh = readme_figures.update(args.readme, check=args.check)
    except (ValueError, FileNotFoundError, paths.CheckoutNotFound) as exc:
        print(f"readme: {exc}", file=sys.stderr)
        return 2
    if args.check and not fresh:
        print("README's headline figures are stale: run `python -m course_lib readme`")
        return 1
    print("README's headline figures are up to date" if fresh else "rewrote README's figures")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m course_lib", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("reproduce", help="run a paper protocol at full size and write reports/")
    p.add_argument("target", help="all, wh, lr, or a section name (see the README)")
    p.add_argument("--seed", type=_seed, default=0, help="the run's seed, an integer ≥ 0")
    p.add_argument(
        "--seeds",
        help="a sweep: seeds as 0-4 or 0,3,7, one Ray task each, aggregated over the seeds"
        " (with --update-artifacts the summary goes to course_lib/data/sweep_summary.json)",
    )
    p.add_argument("--address", help="with --seeds: join this Ray cluster instead of a local one")
    p.add_argument(
        "--also-arithmetic",
        action="append",
        metavar="NAME:SEEDS",
        help="with --seeds: more draws, these seeds under another arithmetic of torch's sums"
        " (generic: ATEN_CPU_CAPABILITY=default with MKL_CBWR=COMPATIBLE), e.g. generic:0-4;"
        " the summary keys them SEED@NAME",
    )
    p.add_argument(
        "--ray-cpus",
        type=int,
        help="the local Ray's CPU count for a run of several sections or seeds, i.e. how many"
        " sections run at once (default: the machine's cores)",
    )
    p.add_argument("--json", action="store_true", help="print the headline figures as JSON")
    p.add_argument("--out", help="folder of the report (default: ./reports)")
    p.add_argument(
        "--update-artifacts",
        action="store_true",
        help="overwrite the committed artifacts in course_lib/data that the chapters load"
        " (default: write them to <out>/artifacts)",
    )
    p.set_defaults(func=_reproduce)

    p = sub.add_parser("release", help="write notebooks/ from solutions/")
    p.add_argument("--check", action="store_true", help="exit 1 listing stale notebooks")
    p.add_argument("--solutions", help="folder of the solution notebooks (default: the checkout's)")
    p.add_argument("--notebooks", help="folder of the student notebooks (default: beside it)")
    p.set_defaults(func=_release)

    p = sub.add_parser("grade", help="grade a class's submitted notebooks into a CSV file")
    p.add_argument("submissions", help="folder of submissions: <student>/<NN_chapter>.ipynb")
    p.add_argument("--out", default="grades.csv", help="the CSV file (default: grades.csv)")
    p.add_argument(
        "--solutions",
        help="folder of the source notebooks whose grade cells (hidden tests included) grade the"
        " submissions (default: the checkout's solutions/)",
    )
    p.add_argument("--notebook-timeout", type=_seconds, default=600.0, help="seconds per notebook")
    p.add_argument(
        "--cell-timeout",
        type=_seconds,
        help="seconds per cell (default: batch_grade.CELL_TIMEOUT, which the course's"
        " nbgrader_config.py gives nbgrader as Execute.timeout)",
    )
    p.add_argument("--case-timeout", type=_seconds, default=30.0, help="seconds per check case")
    p.set_defaults(func=_grade)

    p = sub.add_parser("readme", help="write the README's headline figures from the sweep summary")
    p.add_argument("--check", action="store_true", help="exit 1 if the README is stale")
    p.add_argument("--readme", help="the README to write (default: the checkout's)")
    p.set_defaults(func=_readme)

    p = sub.add_parser(
        "build-kernel",
        help="compile the fused NFQ fit's C kernel into the cache (make's install step runs it)",
    )
    p.add_argument(
        "--target",
        choices=["native", "x86-64-v3", "all"],
        default="native",
        help="native: this processor's build, the one fits use (default); x86-64-v3: the AVX2"
        " build that bench also times",
    )
    p.set_defaults(func=_build_kernel)

    p = sub.add_parser("bench", help="measure the cells' and learners' speed")
    p.add_argument("--json", action="store_true")
    p.add_argument("--only", help="run only benchmarks whose entry contains this text")
    p.set_defaults(func=_bench)

    args = parser.parse_args(argv)
    return args.func(args)
