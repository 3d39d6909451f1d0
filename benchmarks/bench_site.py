"""Catalogue benchmark: the time to build the site for the whole index, and the site's size.

    python benchmarks/bench_site.py              # 3 builds of cards/ with eval/results, the median
    python benchmarks/bench_site.py --repeats 5

Each build is a fresh ``distillhub.site.build_site`` into a new folder, in this process after one untimed
warm-up build (so Jinja2, markdown-it-py and the template compilation are not counted against the first row:
``cold`` is that first build, imports included). The issue's target is under 10 s on the 2-core machine.
Prints one table: the seconds of each phase, then the pages, files and bytes, by kind of file.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="timed builds after the cold one (default: 3)")
    ap.add_argument("--results", type=Path, default=ROOT / "eval" / "results", help="results folder (default: eval/results)")
    args = ap.parse_args()

    start = time.perf_counter()
    from distillhub.site import build_site, collect_catalogue

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-site-") as tmp:
        report = build_site(Path(tmp) / "cold", results=args.results)
        rows.append(("cold build (imports included)", time.perf_counter() - start))
        times, collects = [], []
        for i in range(args.repeats):
            t = time.perf_counter()
            collect_catalogue(results=args.results)
            collects.append(time.perf_counter() - t)
            t = time.perf_counter()
            report = build_site(Path(tmp) / f"warm{i}", results=args.results)
            times.append(time.perf_counter() - t)
        rows.append((f"build, median of {args.repeats}", statistics.median(times)))
        rows.append(("  of which: reading the index and results", statistics.median(collects)))
        out = report.out
        kinds = Counter()
        sizes: Counter[str] = Counter()
        for p in out.rglob("*"):
            if p.is_file():
                kind = p.suffix.lstrip(".") or p.name
                kinds[kind] += 1
                sizes[kind] += p.stat().st_size
    width = 44
    print(f"{'site of ' + str(report.datasets) + ' datasets, ' + str(report.tables) + ' tables':<{width}} {'value':>14}")
    print("-" * (width + 15))
    for label, seconds in rows:
        print(f"{label:<{width}} {seconds:>12.2f} s")
    print(f"{'pages':<{width}} {report.pages:>14,}")
    print(f"{'files':<{width}} {report.files:>14,}")
    print(f"{'bytes':<{width}} {report.bytes:>14,}")
    for kind, n in sorted(kinds.items(), key=lambda kv: -sizes[kv[0]]):
        print(f"{'  ' + kind + ' (' + str(n) + ' files)':<{width}} {sizes[kind]:>14,}")
    verdict = "under" if statistics.median(times) < 10 else "OVER"
    print(f"target: a build under 10 s ({verdict}); warnings: {len(report.warnings)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
