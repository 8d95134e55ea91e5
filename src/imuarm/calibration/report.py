"""Calibration reports: PNG plots (matplotlib, Agg) and the text summary printed at the end of `imuarm calibrate`."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
import numpy as np  # noqa: E402

from imuarm.calibration.model import Calibration, SensorCal  # noqa: E402

_AXES = "xyz"
_COLOURS = ("tab:red", "tab:green", "tab:blue")


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pose_residuals(names, after, path, before=None, unit: str = "m/s²", title: str = "Residual per pose") -> Path:
    """Bar chart of one residual per pose (e.g. ‖a‖ − g), after and optionally before calibration."""
    names = [str(n) for n in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(names) + 2), 3.6))
    if before is not None:
        ax.bar(x - 0.2, before, 0.4, label="before", color="0.7")
        ax.bar(x + 0.2, after, 0.4, label="after", color="tab:blue")
        ax.legend()
    else:
        ax.bar(x, after, 0.6, color="tab:blue")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, names, rotation=60 if len(names) > 8 else 0, fontsize=8)
    ax.set_ylabel(f"residual [{unit}]")
    ax.set_title(title)
    return _save(fig, path)


def plot_gyro_scale_vs_rate(
    rates_rad_s, scales, path, axes=None, scales_std=None, title: str = "Gyro scale factor against rate"
) -> Path:
    """Measured scale factor (measured/commanded rate) against the commanded rate, one point per sweep.

    rates_rad_s, scales: (n,) arrays; axes: (n,) axis index 0..2 or letters per point (default all 'x')."""
    rates = np.degrees(np.asarray(rates_rad_s, dtype=float))
    scales = np.asarray(scales, dtype=float)
    ax_idx = (
        np.zeros(len(rates), dtype=int)
        if axes is None
        else np.array([_AXES.index(a) if isinstance(a, str) else int(a) for a in axes])
    )
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for i in range(3):
        sel = ax_idx == i
        if not np.any(sel):
            continue
        yerr = None if scales_std is None else np.asarray(scales_std, dtype=float)[sel]
        ax.errorbar(rates[sel], scales[sel], yerr=yerr, fmt="o", color=_COLOURS[i], label=f"{_AXES[i]} axis", capsize=3)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("commanded rate [°/s]")
    ax.set_ylabel("scale (measured / commanded)")
    ax.set_title(title)
    ax.legend()
    return _save(fig, path)


def plot_allan(curves, path, title: str = "Overlapping Allan deviation") -> Path:
    """Allan deviation of each triad (AllanCurves or a list of AllanCurve) with the fitted model, N and K marked."""
    items = (
        [
            c
            for c in (getattr(curves, "acc", None), getattr(curves, "gyr", None), getattr(curves, "mag", None))
            if c is not None
        ]
        if hasattr(curves, "gyr")
        else list(curves)
    )
    fig, axs = plt.subplots(1, len(items), figsize=(5.2 * len(items), 4.2), squeeze=False)
    for ax, c in zip(axs[0], items):
        for i in range(3):
            ax.loglog(
                c.taus_s,
                c.adev[:, i],
                color=_COLOURS[i],
                label=f"{_AXES[i]}: N={c.noise_density[i]:.3g}, K={c.random_walk[i]:.3g}",
            )
            ax.loglog(c.taus_s, c.model_adev(c.taus_s)[:, i], color=_COLOURS[i], ls=":", lw=1)
        ax.axvline(1.0, color="0.6", lw=0.7)
        ax.axvline(3.0, color="0.6", lw=0.7, ls="--")
        ax.set_xlabel("τ [s]")
        ax.set_ylabel(f"σ(τ) [{c.unit}]")
        ax.set_title(f"{c.sensor}")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(title)
    return _save(fig, path)


def plot_mag_fit(raw_ut, calibrated_ut, path, field_ut: float | None = None, title: str = "Magnetometer fit") -> Path:
    """Raw and calibrated magnetometer samples in the three planes, and |m| before/after."""
    raw, cal = np.asarray(raw_ut, dtype=float), np.asarray(calibrated_ut, dtype=float)
    fig, axs = plt.subplots(1, 4, figsize=(16, 4))
    for ax, (i, j) in zip(axs[:3], ((0, 1), (0, 2), (1, 2))):
        ax.plot(raw[:, i], raw[:, j], ".", ms=1, color="0.6", label="raw")
        ax.plot(cal[:, i], cal[:, j], ".", ms=1, color="tab:blue", label="calibrated")
        ax.set_aspect("equal", "datalim")
        ax.set_xlabel(f"{_AXES[i]} [µT]")
        ax.set_ylabel(f"{_AXES[j]} [µT]")
    axs[0].legend(markerscale=8)
    n_raw, n_cal = np.linalg.norm(raw, axis=1), np.linalg.norm(cal, axis=1)
    lo, hi = min(n_raw.min(), n_cal.min()), max(n_raw.max(), n_cal.max())
    bins = np.linspace(lo, max(hi, lo * (1 + 1e-6) + 1e-9), 61)  # one range for both: a perfect fit has none
    axs[3].hist(n_raw, bins=bins, color="0.6", alpha=0.7, label="raw")
    axs[3].hist(n_cal, bins=bins, color="tab:blue", alpha=0.7, label="calibrated")
    if field_ut is not None:
        axs[3].axvline(field_ut, color="k", lw=0.8)
    axs[3].set_xlabel("|m| [µT]")
    axs[3].legend()
    fig.suptitle(title)
    return _save(fig, path)


def tumble_plots(result, folder) -> list[Path]:
    """The tumble method's plots: gravity norm per hold, gravity direction per transition."""
    folder = Path(folder)
    holds = [f"{a}-{b}" for a, b in result.detection.segments]
    trans = [f"{t.start}-{t.end}" for t in result.transitions if t.turn_axis is None]
    return [
        plot_pose_residuals(
            holds,
            result.norm_after,
            folder / "acc_gravity_norm.png",
            result.norm_before,
            "m/s²",
            "‖a‖ − g per static hold (samples)",
        ),
        plot_pose_residuals(
            trans,
            result.direction_after_deg,
            folder / "gyr_gravity_direction.png",
            result.direction_before_deg,
            "deg",
            "gravity direction: integrated gyro vs accelerometer, per turn",
        ),
    ]


# ---------------------------------------------------------------------------------------------------------------------
# Text summary.


def _pm(values, stds, fmt="{:+.5f}") -> str:
    return "  ".join(f"{fmt.format(v)} ± {s:.2g}" for v, s in zip(np.ravel(values), np.ravel(stds)))


def _sensor_lines(name: str, sc: SensorCal, unit: str, scale=1.0, scale_unit=None) -> list[str]:
    u = scale_unit or unit
    lines = [
        f"{name}: bias [{u}]  {_pm(np.asarray(sc.bias) * scale, np.asarray(sc.bias_std) * scale)}",
        f"{' ' * len(name)}  K (measured = K·true + b):",
    ]
    for i in range(3):
        lines.append(f"{' ' * len(name)}    {_pm(sc.matrix[i], sc.matrix_std[i])}")
    if np.any(sc.g_sensitivity):
        lines.append(
            f"{' ' * len(name)}  G [(rad/s)/(m/s²)] rows: "
            + " | ".join(_pm(sc.g_sensitivity[i], sc.g_sensitivity_std[i], "{:+.2e}") for i in range(3))
        )
    if np.any(sc.tempco):
        lines.append(
            f"{' ' * len(name)}  tempco [{unit}/°C]  {_pm(sc.tempco, sc.tempco_std, '{:+.2e}')}  "
            f"(T_ref {sc.t_ref_c:g} °C)"
        )
    return lines


def _metric_lines(title: str, d: dict) -> list[str]:
    if not d:
        return []
    out = [f"{title}:"]
    for k, v in d.items():
        text = ", ".join(f"{x:.4g}" for x in v) if isinstance(v, list) else f"{v:.4g}"
        out.append(f"  {k}: {text}")
    return out


def summary_text(cal: Calibration) -> str:
    """Parameters ± 1σ, residuals, validation and warnings, for the end of `imuarm calibrate`."""
    dev = "unknown device" if cal.device_id is None else f"device 0x{cal.device_id:08X}"
    lines = [f"calibration ({cal.method}) of {dev}, {cal.created_utc}"]
    lines += _sensor_lines("acc", cal.acc, "m/s²")
    lines += _sensor_lines("gyr", cal.gyr, "rad/s", 180.0 / math.pi, "°/s")
    if cal.mag is not None:
        m = cal.mag
        lines.append(f"mag: hard iron [µT]  {_pm(m.hard_iron_ut, m.hard_iron_ut_std, '{:+.3f}')}")
        lines.append(
            f"     field {m.field_ut:.2f} ± {m.field_ut_std:.2g} µT, dip {m.dip_deg:.2f} ± {m.dip_deg_std:.2g}°"
        )
    if cal.noise is not None:
        nz = cal.noise
        lines.append(
            f"noise @ {nz.rate_hz:g} Hz: acc N {np.array2string(nz.acc_noise_density, precision=3)} "
            f"m/s²/√Hz, gyr N {np.array2string(nz.gyr_noise_density, precision=3)} rad/s/√Hz"
        )
        lines.append(f"  ekf6 R (roll, pitch, yaw, p, q, r): {np.array2string(nz.ekf6_r, precision=3)}")
    if cal.base_tilt_rad is not None:
        lines.append(f"base tilt (roll, pitch): {np.degrees(cal.base_tilt_rad).round(4).tolist()} °")
    if cal.clock_offset_s is not None:
        lines.append(f"clock offset: {cal.clock_offset_s:.6f} s")
    lines += _metric_lines("residuals", cal.residuals)
    lines += _metric_lines("validation (held out)", cal.validation)
    if cal.kept_nominal:
        lines.append(f"kept nominal (the data do not determine them): {', '.join(cal.kept_nominal)}")
    lines += [f"warning: {w}" for w in cal.warnings]
    return "\n".join(lines)
