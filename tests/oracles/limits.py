"""Test oracle for the supervisor's limit stage (core/limits.c): the pure-Python arithmetic it replaced, kept as it was.

``Limits(config, model).limit(q, p, v, w)`` is the body of the former ``Supervisor._limit`` and its helpers
(``_clamp``, ``_workspace``, ``_joint_scale``, ``_measures``, ``_joint_limit_scale``, ``_kinematics_at``, and
``braking_speed``), with the same operations, in the same order, and the same reason texts. Only the tests import it.

``Supervisor`` is imuarm.teleop.supervisor.Supervisor (its state machine, watchdogs and reasons for faults) with
this stage in place of the C one, and ``braking_speed`` is this module's: the same names as the supervisor module,
so that tests/test_teleop_supervisor.py runs its limit tests on both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imuarm import kinematics as kin
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop import supervisor
from imuarm.teleop.supervisor import Code, Command, CommandKind, Intervention

_MARGIN_EPS = 1e-12  # a margin left this small (rad, m) is the threshold itself, reached up to rounding
_COND_SINGULAR = 1e6  # cond(J) above this: the joint rates are meaningless, the arm is held


def braking_speed(distance_m: float, decel_m_s2: float, reaction_time_s: float) -> float:
    """Largest speed that stops within distance_m: v·t_r + v²/(2a) = d, v = 2d/(t_r + √(t_r² + 2d/a)); 0 if d ≤ 0."""
    if distance_m <= 0.0:
        return 0.0
    # the root of v²/(2a) + v·t_r − d = 0, written without the cancellation of a·(−t_r + √(t_r² + 2d/a))
    return 2.0 * distance_m / (reaction_time_s + math.sqrt(reaction_time_s**2 + 2.0 * distance_m / decel_m_s2))


@dataclass(frozen=True)
class Kinematics:
    jac_inv: np.ndarray | None  # None at a singularity (cond J ≥ _COND_SINGULAR)
    cond: float
    measures: kin.SingularityMeasures
    measure_grads: np.ndarray  # (3, 6): ∂(wrist, elbow, shoulder_m)/∂q


def kinematics_at(q: np.ndarray, model: kin.C3Model) -> Kinematics:
    """Jacobian inverse, singularity measures and their gradients (forward differences) at q."""
    jac = kin.jacobian(q, model)
    cond = float(np.linalg.cond(jac))
    jac_inv = np.linalg.inv(jac) if cond < _COND_SINGULAR else None
    now = kin.singularity_measures(q, model)
    h = 1e-7
    grads = np.empty((3, 6))
    for j in range(6):
        ahead = kin.singularity_measures(q + h * np.eye(6)[j], model)
        grads[:, j] = (
            (ahead.wrist - now.wrist) / h,
            (ahead.elbow - now.elbow) / h,
            (ahead.shoulder_m - now.shoulder_m) / h,
        )
    return Kinematics(jac_inv, cond, now, grads)


class Limits:
    """Speed clamp, then the workspace box per component, then one factor for joints and singularities."""

    def __init__(self, config: TeleopConfig, model: kin.C3Model) -> None:
        self.config, self.model = config, model
        self._kin_cache: tuple[bytes, Kinematics] | None = None

    def limit(self, q, p, v_in, w_in=None) -> tuple[np.ndarray, np.ndarray | None, list[Intervention]]:
        """(v, ω or None, interventions) for the law's v (and ω) at joints q with the TCP at p."""
        iv: list[Intervention] = []
        v = self._clamp(np.asarray(v_in, float).reshape(3), self.config.speed_limit_m_s, "speed", 1e3, "mm/s", iv)
        w = None
        if w_in is not None:
            w = self._clamp(
                np.asarray(w_in, float).reshape(3),
                self.config.angular_speed_limit_rad_s,
                "angular speed",
                180.0 / math.pi,
                "°/s",
                iv,
            )
        v = self._workspace(v, p, iv)
        s = self._joint_scale(np.asarray(q, float), v, np.zeros(3) if w is None else w, iv)
        v = v * s
        w = None if w is None else w * s
        return v, w, iv

    @staticmethod
    def _clamp(v, limit, what, unit_scale, unit, iv) -> np.ndarray:
        n = math.sqrt(float(v.dot(v)))
        if n <= limit:
            return v.copy()
        iv.append(
            Intervention(
                Code.SPEED_CLAMP,
                f"{what} {n * unit_scale:.0f} {unit} clamped to {limit * unit_scale:.0f} {unit}",
                limit / n,
            )
        )
        return v * (limit / n)

    def _workspace(self, v: np.ndarray, p: np.ndarray, iv) -> np.ndarray:
        """Each component toward a wall at most the speed that stops AT the wall: v·t_r + v²/(2a) = distance."""
        cfg, out, p = self.config, v.tolist(), np.asarray(p, dtype=float).tolist()
        lo, hi = [float(x) for x in cfg.workspace_min_m], [float(x) for x in cfg.workspace_max_m]
        if not any(out):
            return np.array(out)
        for i, axis in enumerate("xyz"):
            if out[i] == 0.0:
                continue
            toward_max = out[i] > 0.0
            d = float(hi[i] - p[i]) if toward_max else float(p[i] - lo[i])
            vmax = braking_speed(d, cfg.brake_decel_m_s2, cfg.reaction_time_s)
            if abs(out[i]) <= vmax:
                continue
            wall = f"{axis} {'max' if toward_max else 'min'} {(hi[i] if toward_max else lo[i]) * 1e3:.0f} mm"
            code = Code.WORKSPACE_HALT if vmax == 0.0 else Code.WORKSPACE_SLOWDOWN
            iv.append(
                Intervention(
                    code,
                    f"workspace wall {wall} {max(d, 0.0) * 1e3:.1f} mm away: v{axis} "
                    f"{out[i] * 1e3:+.0f} → {math.copysign(vmax, out[i]) * 1e3:+.0f} mm/s",
                    vmax / abs(out[i]),
                )
            )
            out[i] = math.copysign(vmax, out[i])
        return np.array(out)

    def _joint_scale(self, q: np.ndarray, v: np.ndarray, w: np.ndarray, iv) -> float:
        """s = min(1, (m − m₀)/(−ṁ·T_h)) over the joint limits and singularities, 0 once m ≤ m₀; q̇ = J⁻¹·[v; ω]."""
        twist = np.concatenate([v, w])
        if not np.any(twist):
            return 1.0
        kc = self._kinematics_at(q)
        if kc.jac_inv is None:
            iv.append(Intervention(Code.SINGULARITY_HALT, f"at a singularity (cond J = {kc.cond:.1e}): held", 0.0))
            return 0.0
        qdot = kc.jac_inv @ twist
        scale = self._joint_limit_scale(q, qdot, iv)
        for code_slow, code_halt, m, m0, mdot, describe in self._measures(q, qdot):
            if mdot >= 0.0:
                continue
            gap = m - m0 if m - m0 > _MARGIN_EPS else 0.0  # at the threshold up to rounding: reached
            s = min(1.0, gap / (-mdot * self.config.horizon_s))
            if s < 1.0:
                iv.append(Intervention(code_halt if s == 0.0 else code_slow, f"{describe()}: speed × {s:.2f}", s))
                scale = min(scale, s)
        return scale

    def _measures(self, q: np.ndarray, qdot: np.ndarray):
        """(slow code, halt code, measure m, threshold m₀, rate ṁ, reason text) of each singularity."""
        cfg = self.config
        kc = self._kinematics_at(q)
        now = kc.measures
        # ṁ = ∇m · q̇
        wrist_dot, elbow_dot, shoulder_dot = kc.measure_grads @ qdot
        for name, joint, m, mdot, limit_rad in (
            ("wrist", "J5 {:.1f}° from 0°", now.wrist, wrist_dot, cfg.wrist_singularity_rad),
            ("elbow", "J3 {:.1f}° from 90°", now.elbow, elbow_dot, cfg.elbow_singularity_rad),
        ):
            yield (
                Code.SINGULARITY_SLOWDOWN,
                Code.SINGULARITY_HALT,
                m,
                math.sin(limit_rad),
                float(mdot),
                lambda name=name, joint=joint, m=m, limit_rad=limit_rad: (
                    f"{name} singularity: {joint.format(math.degrees(math.asin(min(m, 1.0))))} "
                    f"(stop at {math.degrees(limit_rad):.1f}°)"
                ),
            )
        m0 = cfg.shoulder_singularity_m
        yield (
            Code.SINGULARITY_SLOWDOWN,
            Code.SINGULARITY_HALT,
            now.shoulder_m,
            m0,
            float(shoulder_dot),
            lambda: (
                f"shoulder singularity: wrist centre {now.shoulder_m * 1e3:.0f} mm from the J1 axis "
                f"(stop at {m0 * 1e3:.0f} mm)"
            ),
        )

    def _joint_limit_scale(self, q: np.ndarray, qdot: np.ndarray, iv) -> float:
        """Margin m = q_max − q (closing at −q̇) and q − q_min (closing at q̇); s = min(1, (m − m₀)/(−ṁ·T_h))."""
        model, cfg = self.model, self.config
        qs, qd = q.tolist(), qdot.tolist()
        q_max, q_min = [float(x) for x in model.q_max], [float(x) for x in model.q_min]
        m = [q_max[i] - qs[i] for i in range(6)] + [qs[i] - q_min[i] for i in range(6)]
        mdot = [-x for x in qd] + qd
        if not any(x < 0.0 for x in mdot):
            return 1.0
        margin, horizon = cfg.joint_margin_rad, cfg.horizon_s
        s = [1.0] * 12
        for k in range(12):
            if mdot[k] < 0.0:
                gap = m[k] - margin if m[k] - margin > _MARGIN_EPS else 0.0
                s[k] = min(1.0, gap / (-mdot[k] * horizon))
        for k in (k for k in range(12) if s[k] < 1.0):
            i, limit = k % 6, (model.q_max if k < 6 else model.q_min)[k % 6]
            code = Code.JOINT_LIMIT_HALT if s[k] == 0.0 else Code.JOINT_LIMIT_SLOWDOWN
            iv.append(
                Intervention(
                    code,
                    f"J{i + 1} {math.degrees(m[k]):.1f}° from its {math.degrees(limit):+.0f}° "
                    f"limit (stop at {math.degrees(cfg.joint_margin_rad):.1f}°), closing at "
                    f"{math.degrees(-mdot[k]):.1f}°/s: speed × {s[k]:.2f}",
                    float(s[k]),
                )
            )
        return float(min(s))

    def _kinematics_at(self, q: np.ndarray) -> Kinematics:
        key = q.tobytes()
        if self._kin_cache is None or self._kin_cache[0] != key:
            self._kin_cache = (key, kinematics_at(q, self.model))
        return self._kin_cache[1]


class Supervisor(supervisor.Supervisor):
    """The product's supervisor with the oracle's limit stage: ``_limit`` is the one place where the state machine
    hands an engaged step to the stage, so the rest (engage, watchdogs, faults) is the product's own code."""

    def __init__(self, config: TeleopConfig | None = None, model: kin.C3Model | None = None) -> None:
        super().__init__(config, model)
        self._oracle: Limits | None = None

    def _limit(self, inp, v_in: np.ndarray, v: list[float]):
        # a new stage when the config or the model is replaced, as the product's _limits_at does
        if self._oracle is None or self._oracle.config is not self.config or self._oracle.model is not self.model:
            self._oracle = Limits(self.config, self.model)
        robot = inp.robot
        q = np.asarray(robot.q_rad, dtype=float)
        p = np.asarray(robot.tcp_pose, dtype=float)[:3, 3]
        v_out, w_out, iv = self._oracle.limit(q, p, v_in, inp.omega_rad_s)
        return Command(CommandKind.VEL, v_out, w_out), self._status(iv, v_in, v_out, w_out)
