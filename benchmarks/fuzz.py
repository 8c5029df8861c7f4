"""The long fuzz run of the input readers (the short one is tests/test_fuzz.py).

    python benchmarks/fuzz.py --cases 500 --seed 1 --jobs 2
    python benchmarks/fuzz.py --kinds glb,png --cases 2000
    python benchmarks/fuzz.py --seed 1 --kinds glb --case 17 --keep /tmp/case

Prints a line per failure as it happens and a progress line every 100 cases,
then the outcome counts per input kind and the failures grouped by message,
each with the case numbers that reproduce it. ``--case`` runs one case alone;
``--keep DIR`` writes the files of every failing case (or of the ``--case``)
under DIR. Exits 1 when a case failed. See tests/fuzzing.py for the mutations
and the outcomes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests import fuzzing


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=500, help="cases per kind (500)")
    p.add_argument("--seed", type=int, default=1, help="run seed (1)")
    p.add_argument(
        "--kinds",
        default=",".join(fuzzing.KINDS),
        help=f"comma-separated input kinds (default all: {','.join(fuzzing.KINDS)})",
    )
    p.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    p.add_argument(
        "--timeout", type=float, default=10.0, help="CPU seconds per case (10)"
    )
    p.add_argument(
        "--memory-gb",
        type=float,
        default=fuzzing.MEMORY_BUDGET / 2**30,
        help="address space a case may add to a warmed-up worker, GiB (4)",
    )
    p.add_argument("--case", type=int, help="run only this case number")
    p.add_argument("--keep", type=Path, help="write failing cases' files here")
    args = p.parse_args(argv)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    unknown = sorted(set(kinds) - set(fuzzing.KINDS))
    if unknown:
        p.error(f"unknown kinds {unknown}; use {', '.join(fuzzing.KINDS)}")

    cases = fuzzing.plan(kinds, args.cases, args.seed, only=args.case)
    print(
        f"{len(cases)} cases ({', '.join(kinds)}), seed {args.seed}, "
        f"{args.jobs} worker(s), {args.timeout:g} CPU s per case",
        flush=True,
    )
    t0 = time.perf_counter()

    def progress(done: int, total: int, r: fuzzing.Result) -> None:
        if r.outcome in fuzzing.FAILURES or args.case is not None:
            first = r.detail.splitlines()[0] if r.detail else ""
            print(
                f"  {r.case.label:<10} {r.outcome:<9} {r.seconds:5.1f} s  "
                f"{r.case.mutation[:70]}\n"
                f"  {'':<10} {first[:150]}",
                flush=True,
            )
        if done % 100 == 0 or done == total:
            rate = done / (time.perf_counter() - t0)
            print(f"[{done}/{total}] {rate:.1f} cases/s", flush=True)

    report = fuzzing.run_cases(
        cases,
        jobs=args.jobs,
        timeout=args.timeout,
        memory=int(args.memory_gb * 2**30),
        progress=progress,
    )
    print()
    print(report.table())
    print(
        f"\n{report.seconds:.1f} s in all, {report.warmup_seconds:.1f} s of it "
        f"warming up {report.worker_starts} worker(s)"
    )
    failures = report.failures()
    if failures:
        print(f"\n{len(failures)} failures, grouped:\n{report.failure_groups()}")
        print(
            f"\nrerun one: python benchmarks/fuzz.py --seed {args.seed} "
            "--kinds KIND --case N --keep DIR"
        )
    if args.keep is not None:
        for r in failures if args.case is None else report.results:
            folder = fuzzing.keep_case(
                r.case, args.keep / r.case.label.replace("#", "-")
            )
            print(f"kept {r.case.label} in {folder}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
