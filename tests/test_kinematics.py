"""The C3 model against hand-derived poses, the EXP URDF chain, numerical derivatives and SPEL+'s own examples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imuarm import kinematics as kin
from imuarm.kinematics import C3Model, KinematicsError

DEG = math.pi / 180.0
MODEL = C3Model.default()


def _q(*deg: float) -> np.ndarray:
    return np.array(deg, dtype=float) * DEG


def _random_joints(rng: np.random.Generator, n: int, model: C3Model = MODEL) -> np.ndarray:
    return rng.uniform(model.q_min, model.q_max, size=(n, 6))


def _pose_error(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m) and rotation error (rad, small-angle) between poses of matching shapes."""
    dp = np.linalg.norm(a[..., :3, 3] - b[..., :3, 3], axis=-1)
    rel = np.swapaxes(a[..., :3, :3], -1, -2) @ b[..., :3, :3]
    # angle of rel: sin from its skew part, cos from its trace (robust near 0 and near π)
    sin = np.linalg.norm(rel - np.swapaxes(rel, -1, -2), axis=(-1, -2)) / (2.0 * math.sqrt(2.0))
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return dp, np.arctan2(sin, cos)


def _same_up_to_turns(q: np.ndarray, q_ref: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Joint vectors equal except that J4 and J6 may differ by whole turns."""
    d = q - q_ref
    d[..., [3, 5]] = (d[..., [3, 5]] + math.pi) % (2.0 * math.pi) - math.pi
    return np.all(np.abs(d) < tol, axis=-1)


# ------------------------------------------------------------------------------ an independent oracle: the URDF


def _rodrigues(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    k = np.array(axis, dtype=float)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * kx @ kx


def _transform(r: np.ndarray = np.eye(3), p: tuple[float, ...] = (0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, p
    return t


# gavanderhoorn/epson_experimental epson_c3_support/urdf/c3a601s_macro.xacro: (joint origin xyz, axis)
URDF_JOINTS = [
    ((0.0, 0.0, 0.1965), (0, 0, 1)),
    ((0.1, 0.0, 0.1235), (0, -1, 0)),
    ((0.0, 0.0, 0.25), (0, -1, 0)),
    ((0.0, 0.0, 0.0), (-1, 0, 0)),
    ((0.25, 0.0, 0.0), (0, -1, 0)),
    ((0.06, 0.0, 0.0), (-1, 0, 0)),
]


def _urdf_tool0(q: np.ndarray) -> np.ndarray:
    """URDF tool0 in base_link: the chain of joint origins and axis rotations, then tool0 at rpy(-π/2, 0, -π/2)."""
    t = np.eye(4)
    for (origin, axis), angle in zip(URDF_JOINTS, q):
        t = t @ _transform(p=origin) @ _transform(_rodrigues(axis, angle))
    tool0 = _rodrigues((0, 0, 1), -math.pi / 2) @ _rodrigues((1, 0, 0), -math.pi / 2)
    return t @ _transform(tool0, (0.005, 0.0, 0.0))


# EXP's `base` (Epson robot frame) is base_link turned by -π/2 about z: poses in it are Rz(+π/2)·(base_link pose).
ROBOT_FROM_BASE_LINK = _transform(_rodrigues((0, 0, 1), math.pi / 2))
# SPEL+ reference (TLSet): at all-zero joints Tool 0's x = robot z, y = robot x, z = robot y.
TOOL0_AT_ZERO = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


# ------------------------------------------------------------------------------------------------ forward kinematics


def test_zero_pose_flange_sits_where_the_urdf_numbers_put_it():
    # arm along robot +y: 0.100 + 0.250 + 0.060 + 0.005 forward, 0.1965 + 0.1235 + 0.250 up
    t = kin.fk(np.zeros(6))
    np.testing.assert_allclose(t[:3, 3], [0.0, 0.415, 0.570], atol=1e-15)


def test_zero_pose_flange_frame_is_epson_tool0():
    np.testing.assert_allclose(kin.fk(np.zeros(6))[:3, :3], TOOL0_AT_ZERO, atol=1e-15)


def test_zero_pose_reads_as_the_controller_shows_it():
    # SPEL+ reference, JA example: all-zero joints show U 0, V -90, W -90
    x, y, z, u, v, w = kin.pose_to_xyzuvw(kin.fk(np.zeros(6)))
    np.testing.assert_allclose([x, y, z, u, v, w], [0.0, 415.0, 570.0, 0.0, -90.0, -90.0], atol=1e-9)


def test_quarter_turn_of_j1_turns_the_flange_about_z():
    # (0, 0.415) turned by +90° about z is (-0.415, 0)
    np.testing.assert_allclose(kin.fk(_q(90, 0, 0, 0, 0, 0))[:3, 3], [-0.415, 0.0, 0.570], atol=1e-15)


def test_j2_at_minus_90_lays_the_upper_arm_forward_and_hangs_the_forearm_down():
    # J2 axis at (0, 0.1, 0.32); upper arm 0.25 forward; forearm + flange 0.315 down
    np.testing.assert_allclose(kin.fk(_q(0, -90, 0, 0, 0, 0))[:3, 3], [0.0, 0.35, 0.005], atol=1e-15)


def test_j3_at_90_stretches_the_forearm_straight_up():
    np.testing.assert_allclose(kin.fk(_q(0, 0, 90, 0, 0, 0))[:3, 3], [0.0, 0.1, 0.885], atol=1e-15)


def test_j5_at_minus_90_points_the_flange_down():
    t = kin.fk(_q(0, 0, 0, 0, -90, 0))
    np.testing.assert_allclose(t[:3, 3], [0.0, 0.35, 0.505], atol=1e-15)
    np.testing.assert_allclose(t[:3, 2], [0.0, 0.0, -1.0], atol=1e-15)


def test_spel_reference_jog_example_has_the_same_signs():
    # SPEL+ reference, JA: JA(0,0,0,90,0.001,-90) shows X slightly negative, U 0, V -90, W -89.999
    x, y, z, u, v, w = kin.pose_to_xyzuvw(kin.fk(_q(0, 0, 0, 90, 0.001, -90)))
    assert x == pytest.approx(-65.0 * math.sin(0.001 * DEG), rel=1e-9)
    np.testing.assert_allclose([u, v, w], [0.0, -90.0, -89.999], atol=1e-9)


def test_fk_agrees_with_the_exp_urdf_chain_at_random_joints():
    rng = np.random.default_rng(11)
    # URDF tool0 → Epson Tool 0 is a constant turn, fixed by the zero pose
    tool0_fix = (ROBOT_FROM_BASE_LINK @ _urdf_tool0(np.zeros(6)))[:3, :3].T @ TOOL0_AT_ZERO
    for q in _random_joints(rng, 200):
        expected = ROBOT_FROM_BASE_LINK @ _urdf_tool0(q) @ _transform(tool0_fix)
        np.testing.assert_allclose(kin.fk(q), expected, atol=1e-14)


def test_origin_height_lowers_every_pose():
    model = C3Model(origin_height_m=0.1965)
    q = _q(10, -20, 30, 40, -50, 60)
    np.testing.assert_allclose(kin.fk(q, model)[:3, 3], kin.fk(q)[:3, 3] - [0.0, 0.0, 0.1965], atol=1e-15)


def test_flange_length_parameter_moves_the_zero_pose_flange():
    model = C3Model(d6_m=0.0595)  # BUAA's figure
    np.testing.assert_allclose(kin.fk(np.zeros(6), model)[:3, 3], [0.0, 0.4095, 0.570], atol=1e-15)


def test_tool_offset_moves_the_tcp_along_the_flange_normal():
    model = MODEL.with_tool(kin.xyzuvw_to_pose(0, 0, 100, 0, 0, 0))
    np.testing.assert_allclose(kin.fk(np.zeros(6), model)[:3, 3], [0.0, 0.515, 0.570], atol=1e-15)


def test_fk_all_frames_sit_on_the_joints():
    frames = kin.fk_all(np.zeros(6))
    np.testing.assert_allclose(frames[1, :3, 3], [0.0, 0.1, 0.32], atol=1e-15)  # J2 axis
    np.testing.assert_allclose(frames[2, :3, 3], [0.0, 0.1, 0.57], atol=1e-15)  # J3 axis
    np.testing.assert_allclose(frames[4, :3, 3], [0.0, 0.35, 0.57], atol=1e-15)  # wrist centre
    np.testing.assert_allclose(frames[6], kin.fk(np.zeros(6)), atol=1e-15)  # flange = TCP without a tool


def test_fk_takes_a_batch_of_joint_vectors():
    q = _random_joints(np.random.default_rng(2), 7).reshape(7, 1, 6)
    batch = kin.fk(q)
    assert batch.shape == (7, 1, 4, 4)
    np.testing.assert_allclose(batch[3, 0], kin.fk(q[3, 0]), atol=0.0)


# ------------------------------------------------------------------------------------------------ inverse kinematics


def test_every_branch_of_thousands_of_random_poses_reproduces_the_pose():
    q = _random_joints(np.random.default_rng(3), 4000)
    target = kin.fk(q)
    branches, reachable = kin.ik_branches(target)
    dp, dr = _pose_error(kin.fk(branches), target[:, None])
    assert reachable.sum() >= 4 * 4000  # at least the four elbow/wrist branches on the original's side
    assert dp[reachable].max() < 1e-9 and dr[reachable].max() < 1e-9


def test_the_original_joints_are_among_the_branches():
    q = _random_joints(np.random.default_rng(4), 4000)
    branches, reachable = kin.ik_branches(kin.fk(q))
    assert np.all(np.any(_same_up_to_turns(branches, q[:, None]) & reachable, axis=1))


def test_ik_all_returns_in_limit_solutions_that_reproduce_the_pose():
    q = _random_joints(np.random.default_rng(5), 300)
    for q0 in q:
        target = kin.fk(q0)
        sols = kin.ik_all(target)
        assert all(s.within_limits and kin.within_limits(s.q_rad) for s in sols)
        dp, dr = _pose_error(kin.fk(np.array([s.q_rad for s in sols])), target)
        assert dp.max() < 1e-9 and dr.max() < 1e-9
        assert any(_same_up_to_turns(s.q_rad, q0) for s in sols)


def test_ik_nearest_returns_the_joints_that_made_the_pose():
    q = _random_joints(np.random.default_rng(6), 300)
    for q0 in q:
        np.testing.assert_allclose(kin.ik_nearest(kin.fk(q0), q0).q_rad, q0, atol=1e-9)


def test_ik_nearest_picks_the_j6_turn_nearest_the_reference():
    q0 = _q(10, -20, 30, 40, -50, 300)  # J6 at 300°, i.e. -60° + one turn
    sol = kin.ik_nearest(kin.fk(q0), q0 + _q(0, 0, 0, 0, 0, 5))
    np.testing.assert_allclose(sol.q_rad, q0, atol=1e-9)
    assert sol.flags.j6flag == 1


def test_a_generic_pose_has_eight_branches_with_eight_flag_sets():
    sols = kin.ik_all(kin.fk(_q(15, 20, 100, 30, -60, 20)))
    assert len(sols) == 8
    assert len({(s.flags.hand, s.flags.elbow, s.flags.wrist) for s in sols}) == 8


def test_out_of_limit_branches_come_only_when_asked_for_and_marked():
    target = kin.fk(_q(0, 30, 60, 20, -40, 10))
    everything = kin.ik_all(target, include_out_of_limits=True)
    inside = kin.ik_all(target)
    assert len(everything) == 8 and len(inside) == 4
    assert sum(not s.within_limits for s in everything) == 4


def test_all_turns_adds_the_j6_equivalent_that_fits_the_limits():
    q0 = _q(10, -20, 30, 40, -50, 30)
    sols = [s for s in kin.ik_all(kin.fk(q0), all_turns=True) if _same_up_to_turns(s.q_rad, q0)]
    np.testing.assert_allclose(sorted(s.q_rad[5] for s in sols), [30 * DEG - 2 * math.pi, 30 * DEG], atol=1e-9)
    assert sorted(s.flags.j6flag for s in sols) == [0, 1]


def test_a_target_out_of_reach_raises_saying_so():
    with pytest.raises(KinematicsError, match="out of reach"):
        kin.ik_all(kin.xyzuvw_to_pose(2000, 0, 500, 0, 0, 180))
    with pytest.raises(KinematicsError, match="out of reach"):
        kin.ik_nearest(kin.xyzuvw_to_pose(0, 700, 570, 0, -90, -90), np.zeros(6))


def test_a_target_reachable_only_outside_the_limits_raises_saying_so():
    target = kin.fk(_q(0, -170, 0, 0, -90, 0))  # J2 10° past its -160° limit
    assert kin.ik_all(target, include_out_of_limits=True)
    with pytest.raises(KinematicsError, match="out of joint limits"):
        kin.ik_all(target)
    with pytest.raises(KinematicsError, match="out of joint limits"):
        kin.ik_nearest(target, np.zeros(6))


def test_a_malformed_target_is_rejected():
    with pytest.raises(ValueError, match="rigid"):
        kin.ik_all(np.diag([1.0, 2.0, 1.0, 1.0]))


# ----------------------------------------------------------------------------------------- flags and singularities


def test_tool_down_in_front_is_righty_above_noflip():
    assert kin.configuration_flags(_q(0, 0, 0, 0, -90, 0)).spel() == "/R /A /NF /J4F0 /J6F0"


def test_flip_is_the_other_sign_of_j5():
    assert kin.configuration_flags(_q(0, 0, 0, 180, 90, 180)).wrist == "F"


def test_a_straight_wrist_counts_as_no_flip():
    assert kin.configuration_flags(_q(0, 0, 0, 0, 0, 0)).wrist == "NF"


def test_a_wrist_centre_behind_j1_is_lefty():
    # J2 at +65° leans the upper arm back: wrist centre 0.1 - 0.25·sin65° + 0.25·cos(65° + 90°) < 0
    assert kin.configuration_flags(_q(0, 65, 90, 0, -90, 0)).hand == "L"


def test_an_elbow_bent_past_the_stretch_is_below():
    assert kin.configuration_flags(_q(0, -30, 120, 0, -90, 0)).elbow == "B"


@pytest.mark.parametrize(
    ("q6_deg", "flag"), [(0, 0), (180, 0), (180.001, 1), (-179, 0), (-180, 1), (360, 1), (-360, 2)]
)
def test_j6_flag_follows_the_spel_ranges(q6_deg, flag):
    assert kin.configuration_flags(_q(0, 0, 0, 0, -90, q6_deg)).j6flag == flag


@pytest.mark.parametrize(("q4_deg", "flag"), [(0, 0), (170, 0), (180, 0), (190, 1), (-190, 1)])
def test_j4_flag_follows_the_spel_ranges(q4_deg, flag):
    assert kin.configuration_flags(_q(0, 0, 0, q4_deg, -90, 0)).j4flag == flag


def test_point_flags_parse_into_the_fields_they_fix():
    assert kin.parse_flags("/R/A/NF/J4F0/J6F1") == {"hand": "R", "elbow": "A", "wrist": "NF", "j4flag": 0, "j6flag": 1}
    assert kin.parse_flags("/L//B/") == {"hand": "L", "elbow": "B"}  # empty parts are skipped, as SPEL+ does


@pytest.mark.parametrize("text", ["R/A", "/", "//", "/R/L", "/R/R", "/r", "/X", "/J4F"])
def test_malformed_point_flags_are_refused(text):
    with pytest.raises(ValueError):
        kin.parse_flags(text)


def test_turn_flags_are_refused_where_only_hand_elbow_and_wrist_are_taken():
    with pytest.raises(ValueError, match="J6F1"):
        kin.parse_flags("/R/J6F1", turns=False)


def test_flags_match_ignores_the_turn_flags_when_asked():
    have = kin.configuration_flags(_q(0, 0, 0, 0, -90, 200))  # /R /A /NF /J4F0 /J6F1
    assert kin.flags_match(have, kin.parse_flags("/R/NF/J6F1"))
    assert not kin.flags_match(have, kin.parse_flags("/J6F0"))
    assert kin.flags_match(have, kin.parse_flags("/J6F0"), turns=False)


def test_j5_at_zero_is_a_wrist_singularity():
    measures = kin.singularity_measures(_q(10, -20, 30, 40, 0, 60))
    assert measures.wrist == 0.0
    assert measures.manipulability < 1e-12


def test_a_singular_wrist_target_keeps_the_reference_split():
    q0 = _q(10, -20, 30, 40, 0, 60)
    sol = kin.ik_nearest(kin.fk(q0), q0)
    assert sol.wrist_singular
    np.testing.assert_allclose(sol.q_rad, q0, atol=1e-9)


def test_a_singular_wrist_spreads_the_change_evenly_over_j4_and_j6():
    # only q4 + q6 = 100° is fixed; from a reference with q4 + q6 = 80° both move by +10°
    q0 = _q(10, -20, 30, 40, 0, 60)
    ref = _q(10, -20, 30, 20, 0, 60)
    sol = kin.ik_nearest(kin.fk(q0), ref)
    np.testing.assert_allclose(sol.q_rad, _q(10, -20, 30, 30, 0, 70), atol=1e-9)
    dp, dr = _pose_error(kin.fk(sol.q_rad), kin.fk(q0))
    assert dp < 1e-9 and dr < 1e-9


def test_ik_all_gives_one_wrist_solution_per_arm_branch_at_a_singular_wrist():
    sols = kin.ik_all(kin.fk(_q(10, -20, 30, 40, 0, 60)), include_out_of_limits=True)
    singular = [s for s in sols if s.wrist_singular]
    assert singular and all(s.flags.wrist == "NF" for s in singular)
    assert len({(s.flags.hand, s.flags.elbow) for s in singular}) == len(singular)


def test_a_wrist_centre_on_the_j1_axis_keeps_j1_of_the_reference():
    # wrist centre on the J1 axis: 0.1 - 0.25·sin q2 + 0.25·cos(q2 + q3) = 0; at q2 = 30° cos(q2 + q3) = 0.1
    q3 = math.acos(0.1) - 30 * DEG
    q0 = np.array([25 * DEG, 30 * DEG, q3, 10 * DEG, -70 * DEG, 5 * DEG])
    assert kin.singularity_measures(q0).shoulder_m < 1e-12
    sol = kin.ik_nearest(kin.fk(q0), q0)
    np.testing.assert_allclose(sol.q_rad, q0, atol=1e-9)


def test_elbow_measure_vanishes_with_the_arm_stretched():
    assert kin.singularity_measures(_q(0, 0, 90, 0, -90, 0)).elbow == pytest.approx(0.0, abs=1e-15)


def test_shoulder_measure_is_the_wrist_centre_distance_from_j1():
    assert kin.singularity_measures(np.zeros(6)).shoulder_m == pytest.approx(0.35, abs=1e-15)


def test_manipulability_is_the_jacobian_determinant_magnitude():
    q = _q(10, -20, 30, 40, -50, 60)
    assert kin.singularity_measures(q).manipulability == pytest.approx(abs(np.linalg.det(kin.jacobian(q))), rel=1e-9)


# ---------------------------------------------------------------------------------------------------------- Jacobian


def _numerical_jacobian(q: np.ndarray, model: C3Model, h: float = 1e-6) -> np.ndarray:
    jac = np.zeros((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        plus, minus = kin.fk(q + dq, model), kin.fk(q - dq, model)
        jac[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
        # ω = vee(Ṙ Rᵀ); Ṙ by central difference
        omega = (plus[:3, :3] - minus[:3, :3]) / (2 * h) @ kin.fk(q, model)[:3, :3].T
        jac[3:, i] = [omega[2, 1], omega[0, 2], omega[1, 0]]
    return jac


@pytest.mark.parametrize("tool_mm", [(0, 0, 0), (30, -20, 120)])
def test_jacobian_matches_central_differences_of_fk(tool_mm):
    model = MODEL.with_tool(kin.xyzuvw_to_pose(*tool_mm, 10, 20, 30))
    rng = np.random.default_rng(7)
    for q in _random_joints(rng, 25):
        np.testing.assert_allclose(kin.jacobian(q, model), _numerical_jacobian(q, model), atol=1e-8)


def test_jacobian_from_frames_is_the_jacobian_of_each_joint_vector_of_a_stack():
    rng = np.random.default_rng(8)
    qs = _random_joints(rng, 10)
    stacked = kin.jacobian_from_frames(kin.fk_all(np.array(qs), MODEL))
    for q, jac in zip(qs, stacked):
        np.testing.assert_array_equal(jac, kin.jacobian(q, MODEL))


# ------------------------------------------------------------------------------------------------------ joint limits


def test_zero_pose_is_within_limits_and_j2_past_65_is_not():
    assert kin.within_limits(np.zeros(6))
    assert not kin.within_limits(_q(0, 66, 0, 0, 0, 0))


def test_limit_margin_is_the_distance_to_the_nearer_limit():
    np.testing.assert_allclose(kin.limit_margin(np.zeros(6)), _q(170, 65, 51, 200, 135, 360), atol=1e-15)
    assert kin.limit_margin(_q(0, 70, 0, 0, 0, 0))[1] == pytest.approx(-5 * DEG, abs=1e-15)


def test_model_carries_the_manual_joint_speeds_in_rad_per_s():
    np.testing.assert_allclose(MODEL.joint_speed_max_rad_s, _q(450, 450, 514, 553, 553, 720), rtol=1e-15)


def test_dh_table_is_the_reference_table():
    expected = np.array(
        [
            [0.320, 0.100, -90 * DEG, 0.0],
            [0.0, 0.250, 0.0, -90 * DEG],
            [0.0, 0.0, 90 * DEG, 180 * DEG],
            [0.250, 0.0, -90 * DEG, 0.0],
            [0.0, 0.0, 90 * DEG, 0.0],
            [0.065, 0.0, 0.0, 0.0],
        ]
    )
    np.testing.assert_allclose(MODEL.dh_table(), expected, atol=1e-15)


def test_model_rejects_a_limit_pair_in_the_wrong_order():
    with pytest.raises(ValueError, match="below"):
        C3Model(joint_min_rad=(1.0, -1, -1, -1, -1, -1), joint_max_rad=(0.5, 1, 1, 1, 1, 1))


# ------------------------------------------------------------------------------------------------- SPEL+ XYZ U V W


def test_u_alone_turns_x_into_y():
    np.testing.assert_allclose(kin.xyzuvw_to_pose(0, 0, 0, 90, 0, 0)[:3, 0], [0, 1, 0], atol=1e-15)


def test_v_alone_turns_z_into_x():
    np.testing.assert_allclose(kin.xyzuvw_to_pose(0, 0, 0, 0, 90, 0)[:3, 2], [1, 0, 0], atol=1e-15)


def test_w_alone_turns_y_into_z():
    np.testing.assert_allclose(kin.xyzuvw_to_pose(0, 0, 0, 0, 0, 90)[:3, 1], [0, 0, 1], atol=1e-15)


def test_uvw_composes_as_rz_ry_rx():
    # Rz(90)·Rx(90): x → y, y → z, z → x (Rx(90)·Rz(90) would send x → z instead)
    expected = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(kin.xyzuvw_to_pose(0, 0, 0, 90, 0, 90)[:3, :3], expected, atol=1e-15)


def test_v0_w180_points_the_tool_straight_down():
    np.testing.assert_allclose(kin.xyzuvw_to_pose(0, 0, 0, 0, 0, 180)[:3, 2], [0, 0, -1], atol=1e-15)


def test_millimetres_become_metres():
    np.testing.assert_allclose(kin.xyzuvw_to_pose(100, -200, 300, 0, 0, 0)[:3, 3], [0.1, -0.2, 0.3], atol=1e-15)


def test_uvw_round_trips_through_a_pose():
    rng = np.random.default_rng(8)
    for _ in range(500):
        point = (*rng.uniform(-600, 600, 3), rng.uniform(-179, 179), rng.uniform(-89, 89), rng.uniform(-179, 179))
        np.testing.assert_allclose(kin.pose_to_xyzuvw(kin.xyzuvw_to_pose(*point)), point, atol=1e-9)


def test_poses_round_trip_through_uvw_including_v_at_90():
    rng = np.random.default_rng(9)
    poses = list(kin.fk(_random_joints(rng, 300))) + [kin.fk(np.zeros(6)), kin.xyzuvw_to_pose(0, 0, 0, 30, 90, 40)]
    for pose in poses:
        dp, dr = _pose_error(kin.xyzuvw_to_pose(*kin.pose_to_xyzuvw(pose)), pose)
        assert dp < 1e-12 and dr < 1e-9
