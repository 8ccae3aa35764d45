"""``hev-eval``: the metrics (Eq. 32-33, Tables III-V) of recorded runs, from their bags.

    hev-eval runs/<run>/bags/<label> [more bags...] [--partial] [--json metrics.json]
    hev-eval FOLDER [FOLDER...] -o DIR [--jobs N | --scheduler ADDR]    (batch: evaluate_batch.py)

A bag recorded by hev-run / hev_bag_record gives the same numbers as hev-run computed for it. A truncated bag (a
recorder that was killed) or one whose last steps are incomplete is an error unless ``--partial``: then the metrics
cover the longest complete prefix of the run and are flagged ``partial`` (with the reason) in the output.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _parser():
    p = argparse.ArgumentParser(prog='hev-eval', description=__doc__.split('\n\n')[0],
                                epilog='Every bag under folders, into a study table: hev-eval FOLDER... -o DIR '
                                       '[--jobs N | --scheduler ADDR] (hev-eval FOLDER -o DIR --help).')
    p.add_argument('bags', nargs='+', help='bag directories (or .mcap files)')
    p.add_argument('--partial', action='store_true',
                   help='evaluate what a truncated or incomplete bag holds (flagged partial)')
    p.add_argument('--period', type=float, default=1.0, help="the recogniser's period T [s] (Eq. 25)")
    p.add_argument('--vehicle', default='', help='vehicle YAML (default config/vehicles/city_bus_18t.yaml)')
    p.add_argument('--json', default=None, help='also write the metrics to this JSON file')
    return p


def main(argv=None) -> int:
    from . import evaluate_batch
    if evaluate_batch.wants_batch(sys.argv[1:] if argv is None else argv):
        return evaluate_batch.main(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    if not (0.0 < args.period <= 60.0):
        print(f'hev-eval: --period: got {args.period}, expected a period in (0, 60] s', file=sys.stderr)
        return 2
    from .offline import RunSpec
    from .report import comparison_table
    from .run import dump_json, evaluate_bag
    labels, metrics, out = [], [], {}
    for bag in args.bags:
        if not Path(bag).exists():
            print(f'hev-eval: {bag}: no such bag (a bag directory or .mcap file)', file=sys.stderr)
            return 2
        spec = RunSpec(period_s=args.period, vehicle_config=args.vehicle)
        try:
            _trace, m = evaluate_bag(bag, spec, allow_partial=args.partial)
        except (ValueError, OSError) as exc:
            print(f'hev-eval: {exc}', file=sys.stderr)
            return 1
        label = Path(bag).name + (' (partial)' if m.get('partial') else '')
        labels.append(label)
        metrics.append(m)
        out[str(bag)] = m
        if m.get('partial'):
            print(f'hev-eval: {bag}: PARTIAL — {m["partial_reason"]}; metrics of the first {m["duration_s"]:.1f} s',
                  file=sys.stderr)
    print(comparison_table(labels, metrics), end='')
    if args.json:
        dump_json(Path(args.json), out)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
