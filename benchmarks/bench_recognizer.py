#!/usr/bin/env python3
"""Benchmark of the style recogniser's batch hot path (budget: >= 1e6 samples/s on one core, the performance
budget of benchmarks/run_all.py).

Fits a StyleRecognizer on synthetic two-class (throttle, accel) data, then times ``delta_p`` on 1e6 samples and
``levels`` on 20 000 one-second windows of 50 samples (50 Hz, Eq. 25).  Prints the median over several
repetitions after a warm-up.  Not a test: it always exits 0 (the numbers are for humans / CI logs).

Usage: .venv/bin/python benchmarks/bench_recognizer.py [--samples N] [--reps R]
"""
import argparse
import statistics
import time

import numpy as np

from hev_style_recognizer import StyleRecognizer


def synthetic(rng, n):
    """Moderate: low throttle, gentle accel; aggressive: higher throttle, wider accel (illustrative only)."""
    xm = np.column_stack([rng.beta(2.0, 5.0, n), rng.normal(0.0, 0.4, n)])
    xa = np.column_stack([rng.beta(4.0, 3.0, n), rng.normal(0.2, 0.9, n)])
    return np.vstack([xm, xa]), np.r_[np.zeros(n, dtype=int), np.ones(n, dtype=int)]


def timed(fn, reps):
    fn()   # warm-up
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--samples', type=int, default=1_000_000)
    ap.add_argument('--reps', type=int, default=7)
    ap.add_argument('--train-per-class', type=int, default=100_000)
    args = ap.parse_args()
    rng = np.random.Generator(np.random.PCG64(12345))
    X, y = synthetic(rng, args.train_per_class)
    t0 = time.perf_counter()
    model = StyleRecognizer().fit(X, y)
    t_fit = time.perf_counter() - t0
    print(f'fit on {X.shape[0]} samples, grid {model.grids_.shape[-1]} points: {t_fit * 1e3:.1f} ms')

    Xq, _ = synthetic(rng, args.samples // 2)
    t = timed(lambda: model.delta_p(Xq), args.reps)
    print(f'delta_p: {Xq.shape[0]} samples, median {t * 1e3:.2f} ms -> {Xq.shape[0] / t:,.0f} samples/s')

    n_win = Xq.shape[0] // 50
    win = Xq[:n_win * 50].reshape(n_win, 50, 2)
    speed = rng.uniform(0.0, 15.0, (n_win, 50))
    t = timed(lambda: model.levels(win, speed), args.reps)
    print(f'levels: {n_win} windows x 50 samples, median {t * 1e3:.2f} ms -> {n_win * 50 / t:,.0f} samples/s')
    one = win[0]
    t = timed(lambda: [model.level(one) for _ in range(1000)], args.reps) / 1000
    print(f'level (single 50-sample window, node path): median {t * 1e6:.1f} us')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
