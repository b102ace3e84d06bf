"""Bad and extreme inputs against the public API (tests/probes.py) and the outcome of each, as a table.

    python tests/benchmarks/probe_inputs.py [--all] [--json PATH]

Outcomes: clear (ValueError/TypeError naming the parameter or port), unclear (another exception, or
a message that does not name the problem), silent (no error where one is due), ok (an extreme input
that must work, and did, with finite results). Without --all only the summary per entry point and
the probes that are not clear are printed.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from probes import classify, probes  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--all", action="store_true", help="print every probe, not only the summary")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    rows = [{"entry": e, "input": label, "outcome": outcome, "message": message}
            for e, label, call, names in probes() for outcome, message in [classify(call, names)]]
    by_entry = collections.defaultdict(collections.Counter)
    for r in rows:
        by_entry[r["entry"]][r["outcome"]] += 1
    print(f"{'entry point':34s} {'probes':>6s} {'clear':>6s} {'ok':>4s} {'unclear':>8s} {'silent':>7s}")
    for entry, counts in by_entry.items():
        print(f"{entry:34s} {sum(counts.values()):6d} {counts['clear']:6d} {counts['ok']:4d} {counts['unclear']:8d} "
              f"{counts['silent']:7d}")
    total = collections.Counter(r["outcome"] for r in rows)
    print(f"{'all':34s} {len(rows):6d} {total['clear']:6d} {total['ok']:4d} {total['unclear']:8d} {total['silent']:7d}")
    for r in rows:
        if args.all or r["outcome"] not in ("clear", "ok"):
            print(f"  {r['entry']} | {r['input']} | {r['outcome']} | {r['message'][:140]}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
