"""Benchmark of the report's EKF (ekf6): batch throughput of the C core and its BROAD errors (one parameter set).

Runnable on its own: `.venv/bin/python bench/bench_ekf6.py [--no-broad] [--samples N]`.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from imuarm.attitude import Ekf6, Ekf6Settings
from imuarm.attitude.broad import benchmark


def synthetic(n: int, rate_hz: float = 285.714, seed: int = 1):
    """n samples of a tumbling, noisy IMU (the filter's cost does not depend on the motion)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    gyr = np.column_stack([np.sin(0.7 * t), 0.5 * np.cos(0.3 * t), 0.2 * np.ones(n)]) + 0.01 * rng.standard_normal(
        (n, 3)
    )
    acc = np.column_stack([np.sin(0.2 * t), np.cos(0.2 * t), 9.0 * np.ones(n)]) + 0.05 * rng.standard_normal((n, 3))
    mag = np.column_stack([10 * np.cos(0.1 * t), 20 * np.sin(0.1 * t), -40 * np.ones(n)])
    return gyr, acc, mag, np.full(n, 1.0 / rate_hz)


def throughput(n: int, repeats: int = 5) -> float:
    """Best-of-repeats samples per second of Ekf6.run (imu_ekf6_run, one C call for all n samples)."""
    gyr, acc, mag, dt = synthetic(n)
    best = float("inf")
    for _ in range(repeats):
        f = Ekf6()
        t0 = time.perf_counter()
        f.run(gyr, acc, mag, dt)
        best = min(best, time.perf_counter() - t0)
    return n / best


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=2_000_000)
    ap.add_argument("--no-broad", action="store_true", help="skip the BROAD trials")
    args = ap.parse_args(argv)
    result = {"ekf6_samples_per_s": throughput(args.samples)}
    print(
        f"ekf6 batch throughput: {result['ekf6_samples_per_s'] / 1e6:.2f} million samples/s "
        f"({args.samples} samples, best of 5; target >= 2)"
    )
    if not args.no_broad:
        rows = benchmark("ekf6", Ekf6Settings())
        print(f"{'BROAD trial':45s} {'total':>7s} {'heading':>8s} {'incl.':>7s}   [deg RMSE, default settings]")
        for r in rows:
            print(f"{r.name:45s} {r.total_deg:7.2f} {r.heading_deg:8.2f} {r.inclination_deg:7.2f}")
        mean = [float(np.mean([getattr(r, k) for r in rows])) for k in ("total_deg", "heading_deg", "inclination_deg")]
        print(f"{'mean of ' + str(len(rows)) + ' trials':45s} {mean[0]:7.2f} {mean[1]:8.2f} {mean[2]:7.2f}")
        result.update(broad_total_deg=mean[0], broad_heading_deg=mean[1], broad_inclination_deg=mean[2])
    return result


if __name__ == "__main__":
    main()
