"""Calibration with the arm on simulated devices: the full method and the seed (report's) method against the truth.

Each device is drawn at random (DeviceModel.random, seeded), put on the virtual arm with a random base tilt (up to
±0.3°) and a random mounting rotation on the plate (up to 1°), and calibrated through the real code paths: the
lock-step SimCell, RobotClient and DeviceLink, the routine writing an MCAP recording, segmentation and the solver.
The same device then runs the seed plan (Table 2) in a fresh cell. Errors are taken against the simulator's truth
(DeviceModel.acc_truth/gyr_truth/mag_truth, at the calibration's reference temperature) with the frames made to
match: the truth acts on board-frame inputs, the fit on flange-frame inputs, K_fl = K·R_mᵀ·R_mountᵀ.

Biases are compared twice: with the truth alone, and with the truth plus the session's mean bias random walk (what
any calibration can see: the walk is excluded from the truth). Uncertainty coverage: the fraction of
|error|/σ ≤ 2 over every parameter of every device (flange-frame K, biases, tempcos, G, tilt, hard iron).

    .venv/bin/python bench/calibration.py [--devices 10] [--jobs 2] [--seed 100] [--keep DIR]

With --keep the recordings (and the truths, pickled) stay in DIR, and a second run with the same DIR only solves
them again (seconds instead of minutes): for trying solver settings.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from imuarm.calibration import plans
from imuarm.calibration.cli import solve_session
from imuarm.calibration.routine import run_plan
from imuarm.calibration.session import read_session
from imuarm.calibration.solve_full import FullSettings, sensor_frame
from imuarm.record import Recorder
from imuarm.sim.cell import SimCell
from imuarm.sim.device_model import DeviceModel

G0 = 9.80665
MG = G0 * 1e-3
DEG = math.pi / 180.0
TARGETS = {
    "acc scale [ppm]": 100.0,
    "acc bias [mg]": 1.0,
    "acc misalignment [deg]": 0.01,
    "gyr scale [ppm]": 200.0,
    "gyr bias [deg/s]": 0.01,
}


def _rotation(rng, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(0, max_deg) * DEG
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k


def _session(seed: int, model, tilt, mount, plan, path):
    """Run `plan` on a fresh cell; returns (session, walk samples at the segment ends)."""
    cell = SimCell.create(seed=seed, base_tilt_rad=(tilt[1], tilt[0]), model=model)  # SimCell takes (pitch, roll)
    cell.world.mount_on_flange(mount)
    robot, link = cell.robot(), cell.device_link()
    sensor = cell.device.sensor
    walks = []

    def progress(p):
        walks.append((cell.world.now(), p.kind, sensor.acc_bias_walk_m_s2, sensor.gyr_bias_walk_rad_s))

    with Recorder(path, source="bench") as rec:
        rec.attach(link)
        session = run_plan(robot, link, plan, recorder=rec, progress=progress)
    return session, walks


def _axis_angles_deg(k_est, k_true) -> np.ndarray:
    u = k_est / np.linalg.norm(k_est, axis=1, keepdims=True)
    v = k_true / np.linalg.norm(k_true, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(u * v, axis=1), -1, 1)))


def _z(err, std) -> list:
    std = np.asarray(std, dtype=float).ravel()
    err = np.asarray(err, dtype=float).ravel()
    return [float(e / s) for e, s in zip(err, std) if s > 0]


def _simulate(seed: int, folder: Path) -> dict:
    """Both sessions of one device, recorded in `folder`, and the truth the bench needs (also pickled there)."""
    rng = np.random.default_rng(10_000 + seed)
    model = DeviceModel.random(seed)
    tilt = rng.uniform(-0.3, 0.3, 2) * DEG  # (roll, pitch)
    mount = np.eye(4)
    mount[:3, :3] = _rotation(rng, 1.0)
    mount[:3, 3] = (0.0, 0.0, 0.03)
    t0 = time.perf_counter()
    _s, walks = _session(seed, model, tilt, mount, plans.full_plan(), folder / f"full_{seed}.mcap")
    sim_s = time.perf_counter() - t0
    _s, s_walks = _session(seed, model, tilt, mount, plans.seed_plan(), folder / f"seed_{seed}.mcap")
    truth = {"model": model, "tilt": tilt, "mount": mount, "walks": walks, "seed_walks": s_walks, "sim_cpu_s": sim_s}
    with open(folder / f"truth_{seed}.pkl", "wb") as f:
        pickle.dump(truth, f)
    return truth


def ferraris_plan(dwell_s: float = 4.0, rate_deg_s: float = 30.0) -> plans.Plan:
    """A Ferraris session done by the arm (imucal's layout): six holds, each axis up (_p) and down (_a), and from each
    _p hold one turn of −360° about that axis (imucal's default sense), at rest before and after it."""
    segs = []
    for a, q_p, q_a, joint in (
        ("x", plans.Q_X_UP, plans.Q_X_DOWN, 4),
        ("y", plans.Q_Y_UP, plans.Q_Y_DOWN, 4),
        ("z", plans.Q_Z_UP, plans.Q_Z_DOWN, 6),
    ):
        start = plans.with_joint(q_p, joint, -180.0 * DEG)
        sweep = plans.make_sweep(f"{a}_rot", start, joint, rate_deg_s * DEG, 360.0 * DEG)
        assert sweep.axis == "-" + a  # +360° of the joint is −360° about the sensor axis
        segs += [
            plans.Static(f"{a}_p", start, dwell_s, up="+" + a),
            sweep,
            plans.Static(f"{a}_p after", sweep.q_end_rad, 1.0),
            plans.Static(f"{a}_a", q_a, dwell_s, up="-" + a),
        ]
    return plans.Plan("ferraris", "full", tuple(segs))


def ferraris_errors(path, model, k_frame, walks) -> dict:
    """Ferraris (imucal if installed, else imuarm's tumble.ferraris, which matches it) on a Ferraris arm session."""
    from imuarm.calibration import tumble
    from imuarm.calibration.segment import nominal_si, segment_session

    session = read_session(path)
    seg = segment_session(session)
    acc, gyr, _mag, temp = nominal_si(session)
    win = {w.name: w for w in seg.statics}
    sections = {n: (int(win[n].rows[0]), int(win[n].rows[-1]) + 1) for n in tumble.FERRARIS_POSES}
    for a in "xyz":  # the turn: from the end of the _p hold to the start of the hold after it
        sections[f"{a}_rot"] = (int(win[f"{a}_p"].rows[-1]) + 1, int(win[f"{a}_p after"].rows[0]))
    k_a, b_a, k_g, b_g, who = _imucal(acc, gyr, sections)
    if k_a is None:
        cal = tumble.ferraris(acc, gyr, float(session.plan.rate_hz), sections)
        k_a, b_a, k_g, b_g, who = cal.acc.matrix, cal.acc.bias, cal.gyr.matrix, cal.gyr.bias, "imuarm"
    t_ref = float(np.mean(temp))
    at, gt = model.acc_truth(t_ref), model.gyr_truth(t_ref)
    acc_walk, gyr_walk = _walk_means(walks)
    ka_true, kg_true = at.K @ k_frame, gt.K @ k_frame
    return {
        "ferraris_by": who,
        "ferraris acc scale [ppm]": 1e6 * (np.linalg.norm(k_a, axis=1) / np.linalg.norm(ka_true, axis=1) - 1),
        "ferraris acc bias [mg]": (b_a - at.bias_m_s2 - acc_walk) / MG,
        "ferraris acc misalignment [deg]": _axis_angles_deg(k_a, ka_true),
        "ferraris gyr scale [ppm]": 1e6 * (np.linalg.norm(k_g, axis=1) / np.linalg.norm(kg_true, axis=1) - 1),
        "ferraris gyr bias [deg/s]": np.degrees(b_g - gt.bias_rad_s - gyr_walk),
    }


def _imucal(acc, gyr, sections):
    """imucal's FerrarisCalibration on the same sections: K (= K_a·R_a, K_g·R_g), b in SI; None if not installed."""
    try:
        import pandas as pd
        from imucal import FerrarisCalibration, ferraris_regions_from_section_list
    except ImportError:
        return None, None, None, None, None
    df = pd.DataFrame(
        np.column_stack([acc, np.degrees(gyr)]), columns=["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]
    )
    sl = pd.DataFrame({k: {"start": a, "end": b} for k, (a, b) in sections.items()}).T
    info = FerrarisCalibration(grav=G0, expected_angle=-360).compute(
        ferraris_regions_from_section_list(df, sl), 100.0, "m/s^2", "deg/s"
    )
    k_a = np.diag(info.K_a) @ info.R_a if np.ndim(info.K_a) == 1 else info.K_a @ info.R_a
    k_g = np.diag(info.K_g) @ info.R_g if np.ndim(info.K_g) == 1 else info.K_g @ info.R_g
    return k_a, np.asarray(info.b_a), k_g, np.radians(np.asarray(info.b_g)), "imucal"


SETTINGS = FullSettings()


def evaluate_device(k: int, base_seed: int, keep: str | None = None) -> dict:
    """Simulate (or, with `keep` holding them already, reuse) one device's sessions, solve them, score them."""
    seed = base_seed + k
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(keep) if keep else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        if (folder / f"truth_{seed}.pkl").exists():
            with open(folder / f"truth_{seed}.pkl", "rb") as f:
                truth = pickle.load(f)
        else:
            truth = _simulate(seed, folder)
        model, tilt, mount = truth["model"], truth["tilt"], truth["mount"]
        k_frame = model.mounting_matrix().T @ mount[:3, :3].T  # truth K_fl = K·R_mᵀ·R_mountᵀ
        out = {"device": seed, "sim_cpu_s": truth["sim_cpu_s"]}
        t0 = time.perf_counter()
        session = read_session(folder / f"full_{seed}.mcap")
        sol = solve_session(session, full_settings=SETTINGS)
        out["solve_s"] = time.perf_counter() - t0
        out["session_s"] = float(session.log_t_s[-1] - session.log_t_s[0])
        out.update(_full_errors(sol, model, k_frame, tilt, truth["walks"]))
        out.update(
            _seed_errors(solve_session(read_session(folder / f"seed_{seed}.mcap")), model, k_frame, truth["seed_walks"])
        )
        f_path = folder / f"ferraris_{seed}.mcap"
        if not f_path.exists():
            _s, truth["ferraris_walks"] = _session(seed, model, tilt, mount, ferraris_plan(), f_path)
            with open(folder / f"truth_{seed}.pkl", "wb") as f:
                pickle.dump(truth, f)
        out.update(ferraris_errors(f_path, model, k_frame, truth["ferraris_walks"]))
    return out


def _walk_at(walks, k: int, t_s) -> np.ndarray:
    """The simulator's bias walk (sampled at every segment's end) interpolated at the times t_s."""
    t = np.array([w[0] for w in walks])
    v = np.array([w[k] for w in walks])
    return np.column_stack([np.interp(t_s, t, v[:, a]) for a in range(3)])


def _walk_means(walks, kinds=("static", "sweep")):
    a = np.array([w[2] for w in walks if w[1] in kinds])
    g = np.array([w[3] for w in walks if w[1] in kinds])
    return a.mean(axis=0), g.mean(axis=0)


def _full_errors(sol, model, k_frame, tilt, walks) -> dict:
    res = sol.full
    cal = res.calibration
    t_ref = res.acc.t_ref_c
    at, gt, mt = model.acc_truth(t_ref), model.gyr_truth(t_ref), model.mag_truth()
    acc_walk = _walk_at(walks, 2, res.acc.walk_t).mean(axis=0)  # the solver's b is the mean over its windows
    gyr_walk = _walk_at(walks, 3, res.gyr.walk_t).mean(axis=0)
    ka_true, kg_true, g_true = at.K @ k_frame, gt.K @ k_frame, gt.g_sensitivity @ k_frame
    a_std = np.sqrt(np.diag(res.acc.cov))
    ka_err, kg_err = res.acc.k_fl - ka_true, res.gyr.k_fl - kg_true
    kg_std = np.array([np.sqrt(np.diag(c[0:3, 0:3])) for c in res.gyr.cov])
    gg_std = np.array([np.sqrt(np.diag(c[3:6, 3:6])) for c in res.gyr.cov])
    gb_std = np.array([math.sqrt(c[6, 6]) for c in res.gyr.cov])
    gc_std = np.array([math.sqrt(c[7, 7]) for c in res.gyr.cov])
    ab = res.acc.bias - (at.bias_m_s2 + acc_walk)
    gb = res.gyr.bias - (gt.bias_rad_s + gyr_walk)
    tc_a = res.acc.tempco - np.array(model.accel.bias_tempco_m_s2_per_c)
    tc_g = res.gyr.tempco - np.array(model.gyro.bias_tempco_rad_s_per_c)
    tilt_err = res.acc.tilt - tilt
    z = {
        "acc K": _z(ka_err, a_std[2:11]),
        "acc b": _z(ab, a_std[11:14]),
        "acc c": _z(tc_a, a_std[14:17]),
        "tilt": _z(tilt_err, a_std[0:2]),
        "gyr K": _z(kg_err, kg_std),
        "gyr G": _z(res.gyr.g_fl - g_true, gg_std),
        "gyr b": _z(gb, gb_std),
        "gyr c": _z(tc_g, gc_std),
    }
    out = {
        "acc scale [ppm]": 1e6 * (np.linalg.norm(res.acc.k_fl, axis=1) / np.linalg.norm(ka_true, axis=1) - 1),
        "acc bias [mg]": ab / MG,
        "acc bias, no walk [mg]": (res.acc.bias - at.bias_m_s2) / MG,
        "acc misalignment [deg]": _axis_angles_deg(res.acc.k_fl, ka_true),
        "acc tempco [mg/C]": tc_a / MG,
        "gyr scale [ppm]": 1e6 * (np.linalg.norm(res.gyr.k_fl, axis=1) / np.linalg.norm(kg_true, axis=1) - 1),
        "gyr bias [deg/s]": np.degrees(gb),
        "gyr bias, no walk [deg/s]": np.degrees(res.gyr.bias - gt.bias_rad_s),
        "gyr misalignment [deg]": _axis_angles_deg(res.gyr.k_fl, kg_true),
        "gyr g-sens [deg/s/g]": np.degrees(res.gyr.g_fl - g_true).ravel() * G0,
        "gyr tempco [deg/s/C]": np.degrees(tc_g),
        "tilt [deg]": np.degrees(tilt_err),
        "mounting [deg]": [math.degrees(np.linalg.norm(_angles(res.r_sensor_to_flange @ sensor_frame(ka_true).T)))],
        "clock offset [ms]": [1e3 * _clock_error(sol, model)],
        "z": z,
    }
    if res.mag is not None:
        f = model.environment.field_ut
        zs = _z(res.mag.hard_iron - mt.hard_iron_ut, np.sqrt(np.diag(res.mag.cov))[11:14])
        out["z"]["mag h"] = zs
        out["mag hard iron [uT]"] = res.mag.hard_iron - mt.hard_iron_ut
        out["mag matrix (K*F) [ppm of F]"] = 1e6 * ((res.mag.k_fl * res.mag.field_ut - mt.K @ k_frame * f) / f).ravel()
        out["mag dip [deg]"] = [math.degrees(res.mag.dip_rad) - model.environment.dip_deg]
    return out


def _angles(r) -> np.ndarray:
    return 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])


def _clock_error(sol, model) -> float:
    c = sol.segmentation.clock
    t_world = model.clock.true_s(c.t_dev_ref_s * 1e6)
    truth = t_world - c.t_dev_ref_s  # t_ctrl − t_dev at the reference sample
    return c.offset_s - truth


def _seed_errors(sol, model, k_frame, walks) -> dict:
    cal = sol.calibration
    t_ref = cal.acc.t_ref_c
    at, gt = model.acc_truth(t_ref), model.gyr_truth(t_ref)
    acc_walk, gyr_walk = _walk_means(walks)
    ka_true, kg_true = at.K @ k_frame, gt.K @ k_frame
    return {
        "seed acc scale [ppm]": 1e6 * (np.diag(cal.acc.matrix) / np.linalg.norm(ka_true, axis=1) - 1),
        "seed acc bias [mg]": (cal.acc.bias - at.bias_m_s2 - acc_walk) / MG,
        "seed acc misalignment [deg]": _axis_angles_deg(cal.acc.matrix, ka_true),
        "seed gyr scale [ppm]": 1e6 * (np.diag(cal.gyr.matrix) / np.linalg.norm(kg_true, axis=1) - 1),
        "seed gyr bias [deg/s]": np.degrees(cal.gyr.bias - gt.bias_rad_s - gyr_walk),
    }


def _table(results: list) -> str:
    keys = [
        k
        for k in results[0]
        if k not in ("device", "z", "sim_cpu_s", "solve_s", "session_s", "ferraris_by") and not k.startswith("seed ")
    ]
    keys = [k for k in keys if not k.startswith("ferraris")]
    fby = results[0].get("ferraris_by", "")
    lines = [
        f"{'parameter':32s} {'target':>8s} {'full: rms':>10s} {'p95':>9s} {'max':>9s} {'≤target':>8s}   "
        f"{'seed: rms':>10s} {'max':>9s}   {'Ferraris (' + fby + '): rms':>10s} {'max':>9s}"
    ]
    for k in keys:
        e = np.abs(np.concatenate([np.ravel(r[k]) for r in results]))
        tgt = TARGETS.get(k)
        others = ""
        for prefix in ("seed ", "ferraris "):
            if prefix + k in results[0]:
                o = np.abs(np.concatenate([np.ravel(r[prefix + k]) for r in results]))
                others += f"   {_rms(o):10.4g} {o.max():9.4g}"
        lines.append(
            f"{k:32s} {('%g' % tgt) if tgt else '':>8s} {_rms(e):10.4g} {np.percentile(e, 95):9.4g} "
            f"{e.max():9.4g} {(f'{100 * np.mean(e <= tgt):.0f} %') if tgt else '':>8s}" + others
        )
    z = np.abs(np.concatenate([v for r in results for v in r["z"].values()]))
    lines.append(
        f"\nuncertainty coverage: {100 * np.mean(z <= 2):.1f} % of {len(z)} |error|/σ ≤ 2 "
        f"({100 * np.mean(z <= 1):.1f} % ≤ 1σ; Gaussian: 95.4 %, 68.3 %); rms z {_rms(z):.2f}"
    )
    groups = []
    for g in results[0]["z"]:
        zg = np.abs(np.concatenate([r["z"][g] for r in results]))
        groups.append(f"{g} {100 * np.mean(zg <= 2):.0f} % (rms z {_rms(zg):.2f}, n {len(zg)})")
    lines.append("  per group, |error|/σ ≤ 2: " + "; ".join(groups))
    solve = np.array([r["solve_s"] for r in results])
    sess = np.array([r["session_s"] for r in results])
    lines.append(
        f"session {sess.mean() / 60:.1f} min; solve from the recording (read + segment + solve): "
        f"mean {solve.mean():.2f} s, max {solve.max():.2f} s; simulation "
        f"{np.mean([r['sim_cpu_s'] for r in results]):.0f} s CPU per session"
    )
    return "\n".join(lines)


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--devices", type=int, default=10)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=100, help="first device seed")
    p.add_argument("--keep", default=None, help="folder for the recordings and truths; reused if already there")
    p.add_argument(
        "--walk-min",
        type=float,
        default=None,
        help="the walks' least q as a multiple of the typical one (default: the solver's)",
    )
    p.add_argument("--walk-fixed", type=float, default=None, help="the walks' q fixed at this multiple of typical")
    args = p.parse_args(argv)
    global SETTINGS
    d = FullSettings()
    if args.walk_min is not None:
        SETTINGS = FullSettings(
            acc_walk_min_m_s2_sqrt_s=args.walk_min * d.acc_walk_start_m_s2_sqrt_s,
            gyr_walk_min_rad_s_sqrt_s=args.walk_min * d.gyr_walk_start_rad_s_sqrt_s,
        )
    if args.walk_fixed is not None:
        SETTINGS = FullSettings(
            acc_walk_m_s2_sqrt_s=args.walk_fixed * d.acc_walk_start_m_s2_sqrt_s,
            gyr_walk_rad_s_sqrt_s=args.walk_fixed * d.gyr_walk_start_rad_s_sqrt_s,
        )
    t0 = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
        results = pool.starmap(evaluate_device, [(k, args.seed, args.keep) for k in range(args.devices)])
    print(
        f"calibration bench: {args.devices} simulated devices (seeds {args.seed}..{args.seed + args.devices - 1}), "
        f"full plan vs the seed plan, {time.perf_counter() - t0:.0f} s\n"
    )
    print(_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
