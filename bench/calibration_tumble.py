"""Benchmark: calibration without an arm on the imucal example session and on a simulated session with known
parameters; imuarm's automatic (imu_tk-style) method and its Ferraris solve against the `imucal` package.

Run: .venv/bin/python bench/calibration_tumble.py   (imucal is optional: `pip install imucal`; without it only
imuarm's rows are printed). Every calibration is scored with the same yardsticks: the gravity-norm residual over
the automatically found static holds, and the integrated angle of the three 360° turns.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from imuarm.calibration import tumble as tb
from imuarm.calibration.tables import read_table

DATA = Path(__file__).resolve().parents[2] / "shared/data/imucal"
CSV, SECTIONS = DATA / "example_ferraris_session.csv", DATA / "example_ferraris_session_list.json"
RATE_HZ, GRAVITY = 102.4, 9.81  # imucal's default gravity, so that the scales compare one to one

try:
    import pandas as pd
    from imucal import FerrarisCalibration, ferraris_regions_from_section_list
except ImportError:  # the comparison is optional
    FerrarisCalibration = None


def _imucal(table, sections):
    """imucal's Ferraris on the same data: returns (calibrate(acc, gyr) → SI, parameters, seconds)."""
    df = pd.DataFrame(
        np.column_stack([table.acc_m_s2, np.degrees(table.gyr_rad_s)]),
        columns=["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"],
    )
    sl = pd.DataFrame({k: {"start": a, "end": b} for k, (a, b) in sections.items()}).T
    t0 = time.perf_counter()
    regions = ferraris_regions_from_section_list(df, sl)
    info = FerrarisCalibration(grav=GRAVITY, expected_angle=-360).compute(regions, RATE_HZ, "m/s^2", "deg/s")
    dt = time.perf_counter() - t0

    def apply(acc, gyr):
        a, g = info.calibrate(acc, np.degrees(gyr), "m/s^2", "deg/s")
        return a, np.radians(g)

    params = {
        "acc_scale": np.diag(info.K_a),
        "acc_bias": info.b_a,
        "gyr_scale": np.diag(info.K_g),
        "gyr_bias_deg_s": info.b_g,
    }
    return apply, params, dt


def _ours(cal):
    def apply(acc, gyr):
        a = cal.acc.apply(acc)
        return a, cal.gyr.apply(gyr, specific_force=a)

    # imucal's K_a is the row norm of our K (its R has unit rows): compare like with like.
    params = {
        "acc_scale": np.linalg.norm(cal.acc.matrix, axis=1),
        "acc_bias": cal.acc.bias,
        "gyr_scale": np.linalg.norm(cal.gyr.matrix, axis=1),
        "gyr_bias_deg_s": np.degrees(cal.gyr.bias),
    }
    return apply, params


def _score(apply, table, holds, sections):
    """Gravity-norm rms over the holds (m/s²) and each turn's integrated angle about its axis (deg)."""
    acc, gyr = apply(table.acc_m_s2, table.gyr_rad_s)
    norms = np.array([np.linalg.norm(acc[a:b].mean(axis=0)) - GRAVITY for a, b in holds])
    turns = []
    for i, name in enumerate(tb.FERRARIS_TURNS):
        s, e = sections[name]
        # Bias: the mean of the neighbouring holds after calibration (what is left of it), as for every method.
        rest = np.mean([gyr[a:b].mean(axis=0) for a, b in holds], axis=0)
        turns.append(math.degrees(np.sum(gyr[s:e, i] - rest[i]) / RATE_HZ))
    return float(np.sqrt(np.mean(norms**2))), turns


def _row(name, params, score, seconds):
    rms, turns = score
    f = lambda v, p=5: " ".join(f"{x:+.{p}f}" for x in v)  # noqa: E731
    print(
        f"{name:<26} K_a {f(params['acc_scale'])} | b_a {f(params['acc_bias'], 3)} | K_g {f(params['gyr_scale'])} "
        f"| b_g {f(params['gyr_bias_deg_s'], 3)} °/s | ‖a‖−g rms {rms:.4f} m/s² | turns {f(turns, 2)} ° "
        f"| {1000 * seconds:.0f} ms"
    )


def main() -> int:
    if not CSV.exists():
        print(f"bench/calibration_tumble: {CSV} not found")
        return 0
    table = read_table(CSV, rate_hz=RATE_HZ, gyr_unit="deg/s")
    sections = tb.read_sections(SECTIONS)
    holds = tb.detect_static(table.acc_m_s2, table.gyr_rad_s, RATE_HZ).segments
    print(f"imucal example session: {len(table)} samples at {RATE_HZ} Hz, {len(holds)} static holds found")
    identity = (
        lambda a, g: (a, g),
        {"acc_scale": np.ones(3), "acc_bias": np.zeros(3), "gyr_scale": np.ones(3), "gyr_bias_deg_s": np.zeros(3)},
    )
    _row("uncalibrated", identity[1], _score(identity[0], table, holds, sections), 0.0)
    results = {}
    for name, fn in (
        ("imuarm tumble (held out)", lambda: tb.calibrate_table(table, gravity_m_s2=GRAVITY).calibration),
        (
            "imuarm tumble (+360° turns)",
            lambda: tb.calibrate_table(table, gravity_m_s2=GRAVITY, turn_angle_deg=360.0).calibration,
        ),
        ("imuarm Ferraris", lambda: tb.ferraris(table.acc_m_s2, table.gyr_rad_s, RATE_HZ, sections, -360.0, GRAVITY)),
    ):
        t0 = time.perf_counter()
        cal = fn()
        dt = time.perf_counter() - t0
        apply, params = _ours(cal)
        results[name] = params
        _row(name, params, _score(apply, table, holds, sections), dt)
    if FerrarisCalibration is None:
        print("imucal not installed: `pip install imucal` for the comparison")
        return 0
    apply, params, dt = _imucal(table, sections)
    _row("imucal Ferraris", params, _score(apply, table, holds, sections), dt)
    ours = results["imuarm Ferraris"]
    for key in ("acc_scale", "gyr_scale"):
        print(f"ratio imuarm Ferraris / imucal, {key}: {' '.join(f'{x:.6f}' for x in ours[key] / params[key])}")
    print(
        "bias difference imuarm − imucal (acc m/s², gyr °/s): "
        f"{' '.join(f'{x:+.4f}' for x in ours['acc_bias'] - params['acc_bias'])} | "
        f"{' '.join(f'{x:+.4f}' for x in ours['gyr_bias_deg_s'] - params['gyr_bias_deg_s'])}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
