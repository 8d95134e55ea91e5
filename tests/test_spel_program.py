"""The SPEL+ program (controller/spel/) checked against docs/controller-protocol.md and SPEL+'s documented rules.

The program cannot run here, so these checks are structural: the spec's command table, error codes, states, stop
reasons and defaults are parsed from the spec itself (the independent expectation) and looked for in the SPEL+
sources; SPEL+ rules that bite at build or run time (Here in a CP target, leaving a loop other than by Exit,
EPSON RC+ 5.0 array and port limits) are checked in the code.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from pathlib import Path

import pytest
from spelcheck_module import spelcheck

ROOT = Path(__file__).resolve().parents[1]
SPEL_DIR = ROOT / "controller" / "spel"
SPEC = ROOT / "docs" / "controller-protocol.md"

MOTION_STATEMENTS = (
    "Go",
    "Move",
    "Jump3",
    "Jump3CP",
    "Arc",
    "Arc3",
    "TGo",
    "TMove",
    "BGo",
    "BMove",
    "Pass",
    "Pulse",
    "JTran",
    "PTran",
    "CVMove",
)


# ---- reading the sources -----------------------------------------------------------------------------------------


def _strip_comment(line: str) -> str:
    """The line without its ' comment (a ' inside a string literal is not a comment)."""
    in_string = False
    for i, ch in enumerate(line):
        if ch == '"':
            in_string = not in_string
        elif ch == "'" and not in_string:
            return line[:i].rstrip()
    return line.rstrip()


@lru_cache(maxsize=None)
def _sources() -> dict[str, list[str]]:
    files = sorted(SPEL_DIR.glob("*.prg")) + sorted(SPEL_DIR.glob("*.inc"))
    return {f.name: [_strip_comment(ln) for ln in f.read_text(encoding="ascii").splitlines()] for f in files}


@lru_cache(maxsize=None)
def _functions() -> dict[str, tuple[str, list[str]]]:
    """Function name -> (file, code lines between Function and Fend)."""
    found: dict[str, tuple[str, list[str]]] = {}
    for name, lines in _sources().items():
        current, body = None, []
        for ln in lines:
            m = re.match(r"\s*Function\s+(\w+\$?)", ln)
            if m:
                current, body = m.group(1), []
            elif re.match(r"\s*Fend\b", ln):
                if current is not None:
                    assert current not in found, f"function {current} defined twice"
                    found[current] = (name, body)
                current = None
            elif current is not None:
                body.append(ln)
    return found


def _body(function: str) -> list[str]:
    assert function in _functions(), f"the SPEL+ sources have no Function {function}"
    return _functions()[function][1]


@lru_cache(maxsize=None)
def _defines() -> dict[str, str]:
    defines = {}
    for ln in _sources()["imuarm.inc"]:
        m = re.match(r"#define\s+(\w+)\s+(.+)$", ln)
        if m:
            defines[m.group(1)] = m.group(2).strip()
    return defines


def _define_number(name: str) -> float:
    assert name in _defines(), f"imuarm.inc has no #define {name}"
    return float(_defines()[name])


def _code_lines() -> list[tuple[str, str]]:
    return [(name, ln) for name, lines in _sources().items() for ln in lines if ln.strip()]


_split_args = spelcheck.split_top  # top-level comma-separated parts: the checker's own splitter


# ---- reading the spec --------------------------------------------------------------------------------------------


@lru_cache(maxsize=None)
def _spec() -> str:
    return SPEC.read_text(encoding="utf-8")


def _spec_section(start: str, end: str) -> str:
    text = _spec()
    i = text.index(start)
    return text[i : text.index(end, i)]


def _arity_of(cell: str) -> set[int]:
    """Allowed argument-field counts of a command-table 'arguments' cell, e.g. `<x>,…,<w>[,<flags>]` -> {6, 7}."""
    cell = cell.replace("`", "").strip()
    if cell in ("—", "-", ""):
        return {0}
    optional = re.findall(r"\[(.*?)\]", cell)
    base = re.sub(r"\[.*?\]", "", cell)

    def count(part: str) -> int:
        n = 0
        for m in re.finditer(r"<(\D*?)(\d+)>,…,<\1(\d+)>", part):  # <j1>,…,<j6>
            n += int(m.group(3)) - int(m.group(2)) + 1
        part = re.sub(r"<\D*?\d+>,…,<\D*?\d+>", "", part)
        n += len(re.findall(r"<[^>]*>", part))
        if n == 0:  # bare words: ON | OFF is one field, ",CP" is one field
            words = [w for w in re.split(r"[,\s]+", re.sub(r"\\?\|\s*\w+", "", part)) if re.fullmatch(r"[A-Z]+", w)]
            n = len(words)
        return n

    n_base = count(base)
    return {n_base} | {n_base + count(opt) for opt in optional}


@lru_cache(maxsize=None)
def _spec_commands() -> dict[str, set[int]]:
    section = _spec_section("### Commands", "`STATUS` values")
    rows = re.findall(r"^\| `([A-Z]+)` \| (.*?) \|", section, flags=re.M)
    assert len(rows) >= 20, "the spec's command table did not parse"
    return {word: _arity_of(args) for word, args in rows}


@lru_cache(maxsize=None)
def _spec_error_codes() -> set[int]:
    section = _spec_section("### Error codes", "## 3.")
    codes = {int(c) for c in re.findall(r"^\| (\d+) \|", section, flags=re.M)}
    assert len(codes) >= 10, "the spec's error-code table did not parse"
    return codes


@lru_cache(maxsize=None)
def _spec_states() -> list[str]:
    section = _spec_section("## 4. States", "## 5.")
    states = re.findall(r"^\| `([A-Z]+)` \|", section, flags=re.M)
    assert len(states) >= 5, "the spec's state table did not parse"
    return states


@lru_cache(maxsize=None)
def _spec_stop_reasons() -> list[str]:
    m = re.search(r"reason\s+of\s+the\s+last\s+stop\s*\(([^)]*)\)", _spec())
    assert m, "the spec's list of stop reasons did not parse"
    return re.findall(r"`([A-Z]+)`", m.group(1))


def _spec_number(pattern: str, group: int = 1) -> float:
    m = re.search(pattern, _spec())
    assert m, f"the spec has no match for {pattern!r}"
    return float(m.group(group).replace(" ", "").replace("\u202f", "").replace("\u2009", "").replace("\u00a0", ""))


# ---- the command table -----------------------------------------------------------------------------------------


def _dispatched_words() -> set[str]:
    return set(re.findall(r'g_cmd\$ = "([A-Z]+)"', "\n".join(_body("Dispatch"))))


def test_the_dispatcher_serves_exactly_the_commands_of_the_spec():
    assert _dispatched_words() == set(_spec_commands())


def test_every_dispatched_command_calls_a_handler_that_exists():
    calls = re.findall(r"Call (\w+)", "\n".join(_body("Dispatch")))
    assert len(calls) == len(_spec_commands())
    missing = [c for c in calls if c not in _functions()]
    assert not missing, f"Dispatch calls functions that are not defined: {missing}"


def test_the_field_counts_are_the_spec_s():
    body = "\n".join(_body("ArityCode"))
    table = {
        w: {int(a), int(b)}
        for w, a, b in re.findall(r'cmd\$ = "([A-Z]+)" Then\s+ArityCode = ArityIs\(n, (\d+), (\d+)\)', body)
    }
    assert table == _spec_commands()


def test_hello_names_the_rc180_dialect_and_the_robot_of_the_spec():
    dialect = re.search(r"dialect `(\w+)` \(the SPEL\+ program\)", _spec()).group(1)
    robot = re.search(r"robot `([\w-]+)`", _spec()).group(1)
    assert f',imuarm-ctrl," + FmtInt$(PROTOCOL_VERSION) + ",{dialect},{robot}"' in "\n".join(_body("CmdHello"))
    assert _define_number("PROTOCOL_VERSION") == _spec_number(r"Protocol version: \*\*(\d+)\*\*")


# ---- error codes, states, stop reasons ---------------------------------------------------------------------------


def test_the_error_codes_defined_are_exactly_the_spec_s():
    defined = {int(v) for k, v in _defines().items() if k.startswith("E_")}
    assert defined == _spec_error_codes()


def test_every_error_code_is_used_by_the_program():
    code = "\n".join(ln for name, ln in _code_lines() if name.endswith(".prg"))
    unused = [k for k in _defines() if k.startswith("E_") and not re.search(rf"\b{k}\b", code)]
    assert not unused, f"error codes defined but never answered: {unused}"


@pytest.mark.parametrize("kind,function,prefix", [("state", "StateName$", "ST_"), ("stop reason", "StopName$", "SR_")])
def test_every_name_of_the_spec_is_spelled_by_the_program(kind, function, prefix):
    names = _spec_states() if kind == "state" else _spec_stop_reasons()
    spelled = re.findall(r'= "([A-Z]+)"', "\n".join(_body(function)))
    assert sorted(spelled) == sorted(names)
    defined = sorted(k[len(prefix) :] for k in _defines() if k.startswith(prefix))
    assert defined == sorted(names), f"#define {prefix}* do not match the spec's {kind}s"


# ---- defaults ------------------------------------------------------------------------------------------------

SPEC_DEFAULTS = [
    ("CMD_TCP_PORT", r"\*\*command port\*\* \(default (\d+)"),
    ("MON_TCP_PORT", r"\*\*monitor port\*\* \(default (\d+)"),
    ("T_SEG_S", r"\*\*T_seg = ([\d.]+) s\*\*"),
    ("DEF_WATCHDOG_S", r"\| `WATCHDOG` \| ([\d.]+) s \|"),
    ("WATCHDOG_MIN_S", r"\| `WATCHDOG` \| [\d.]+ s \| ([\d.]+)\.\."),
    ("WATCHDOG_MAX_S", r"\| `WATCHDOG` \| [\d.]+ s \| [\d.]+\.\.([\d.]+) s"),
    ("LOW_SPEEDS_CAP_MM_S", r"\| `SpeedS` \| (\d+) mm/s \|"),
    ("LOW_ACCELS_CAP_MM_S2", r"\| `AccelS` \| (\d+) mm/s² \|"),
    ("LOW_SPEED_CAP_PCT", r"\| `Speed` \| (\d+) % \|"),
    ("LOW_ACCEL_CAP_PCT", r"\| `Accel` \| (\d+) % \|"),
    ("LOW_TCP_CAP_MM_S", r"\| TCP of point-to-point motions \| (\d+) mm/s \|"),
    ("HIGH_CAP_MM_S", r"`HIGH`: TCP and flange (\d+) mm/s"),
    ("LOW_ANGULAR_CAP_DEG_S", r"`LOW`: the Power Low caps below, \\\|ω\\\| (\d+) °/s"),
    ("HIGH_ANGULAR_CAP_DEG_S", r"`HIGH`: TCP and flange \d+ mm/s, \\\|ω\\\| (\d+) °/s"),
    ("DECEL_MIN_MM_S2", r"decel ≥ (\d+) mm/s²"),
    ("DEF_SPEED_MM_S", r"\| `SPEED` \| (\d+) mm/s"),
    ("DEF_ACCEL_MM_S2", r"\| `SPEED` \| \d+ mm/s, (\d+) mm/s²"),
    ("DEF_DECEL_MM_S2", r"\| `SPEED` \| \d+ mm/s, \d+ mm/s², (\d+) mm/s²"),
    ("HIGH_ACCEL_CAP_MM_S2", r"accel/decel ≤ (\d+) mm/s² \(`HIGH`\)"),
    ("DEF_SPEEDJ_PCT", r"\| `SPEEDJ` \| (\d+) %"),
    ("DEF_ACCELJ_PCT", r"\| `SPEEDJ` \| \d+ %, (\d+) %"),
    ("DEF_DECELJ_PCT", r"\| `SPEEDJ` \| \d+ %, \d+ %, (\d+) %"),
    ("LOG_CAP", r"the last ([\d \u202f\u2009\u00a0]+) entries"),
    ("WRIST_SINGULAR_DEG", r"\|J5\| < (\d+)°"),
    ("GRIP_TIMEOUT_S", r"\*\*gripper time-out of ([\d.]+) s\*\*"),
    ("GRIP_OUT_CLOSE", r"`GRIP_OUT_CLOSE` (\d+)"),
    ("GRIP_OUT_OPEN", r"`GRIP_OUT_OPEN` (\d+)"),
    ("GRIP_IN_CLOSED", r"`GRIP_IN_CLOSED` (\d+)"),
    ("GRIP_IN_OPEN", r"`GRIP_IN_OPEN` (\d+)"),
]


@pytest.mark.parametrize("name,pattern", SPEC_DEFAULTS, ids=[d[0] for d in SPEC_DEFAULTS])
def test_the_program_s_defaults_are_the_spec_s(name, pattern):
    assert _define_number(name) == _spec_number(pattern)


def test_the_default_workspace_is_the_spec_s():
    m = re.search(r"\| workspace \| x (\S+)\.\.(\S+), y (\S+)\.\.(\S+), z (\S+)\.\.(\S+) mm", _spec())
    assert m, "the spec's default workspace did not parse"
    want = [float(v.replace("−", "-")) for v in m.groups()]
    got = [_define_number(n) for n in ("WS_XMIN", "WS_XMAX", "WS_YMIN", "WS_YMAX", "WS_ZMIN", "WS_ZMAX")]
    assert got == want


def test_logget_takes_at_most_the_spec_s_count_of_entries():
    limit = int(_spec_number(r"<count ≤ (\d+)>"))
    assert f"code = NumArg(1, 0, {limit})" in "\n".join(_body("CmdLogGet"))


def test_the_ports_the_program_listens_on_are_the_defaults():
    code = "\n".join(ln for _, ln in _code_lines())
    assert re.search(r"SetNet #201, PC_HOST, CMD_TCP_PORT,", code)
    assert re.search(r"SetNet #202, PC_HOST, MON_TCP_PORT,", code)
    assert re.search(r"OpenNet #201 As Server", code) and re.search(r"OpenNet #202 As Server", code)


@pytest.mark.parametrize("function,after", [("InitProgram", None), ("MotorOnNow", "Motor On")])
def test_power_low_is_set_at_start_and_after_motor_on(function, after):
    body = [ln.strip() for ln in _body(function)]
    assert "Power Low" in body, f"{function} does not set Power Low"
    if after is not None:
        assert after in body and body.index("Power Low") > body.index(after)
    assert not any(ln == "Power High" for ln in body)


def test_power_high_is_reached_only_through_the_power_command():
    holders = [f for f, (_, body) in _functions().items() if any(ln.strip() == "Power High" for ln in body)]
    assert holders == ["SetPower"]
    assert "SetPower" in "\n".join(_body("CmdPower"))


# ---- motion rules --------------------------------------------------------------------------------------------


def _motion_lines() -> list[tuple[str, str]]:
    pattern = re.compile(rf"\s*({'|'.join(MOTION_STATEMENTS)})\s")
    return [(name, ln) for name, ln in _code_lines() if pattern.match(ln)]


def test_the_program_has_the_motion_statements_it_needs():
    kinds = {ln.split()[0] for _, ln in _motion_lines()}
    assert {"Go", "Move"} <= kinds
    assert any(" CP " in ln for _, ln in _motion_lines() if ln.split()[0] == "Move")


def test_here_is_never_a_motion_target():
    offending = [ln for _, ln in _motion_lines() if re.search(r"\bHere\b", ln, flags=re.I)]
    assert not offending, f"Here in a motion statement breaks the CP blend: {offending}"


def test_here_is_not_used_at_all():
    # Here in another task than the moving one stops that task with an error (SPEL+ ref. Here)
    offending = [ln for _, ln in _code_lines() if re.search(r"\bHere\b", ln, flags=re.I)]
    assert not offending


def test_every_motion_statement_ends_on_the_stop_bit():
    # Go and Move document inline only Till Sw(n) = On|Off (SPEL+ ref. Go p353, Move p551): the memory-bit
    # condition is set by the Till statement (p829) and every motion ends with a bare Till that uses it
    lines = _motion_lines()
    assert lines
    missing = [ln for _, ln in lines if not ln.rstrip().endswith(" Till")]
    assert not missing, f"motion statements that STOP, the watchdog and link loss could not end: {missing}"
    assert [ln.strip() for ln in _body("ArmStopCondition")] == ["Till MemSw(MB_STOP) = On"]
    for function in ("RunQueued", "RunStream"):
        body = [ln.strip() for ln in _body(function) if ln.strip() and not re.match(r"(Long|Double) ", ln.strip())]
        assert body[0] == "Call ArmStopCondition", f"{function} moves before it sets the stop condition"


def test_streaming_segments_chain_from_the_commanded_target():
    body = [ln.strip() for ln in _body("NextSegment") if not ln.strip().startswith(("Long ", "Double "))]
    assert body[0] == "P(PT_PEND) = P(PT_PLAN)"  # the planner plans from the base the motion task set
    assert "P(PT_PLAN) = P(PT_CMD)" in [ln.strip() for ln in _body("ReadBase")]
    assert "P(PT_NEXT) = P(PT_PEND)" in [ln.strip() for ln in _body("PlannerTask")]
    assert "P(PT_GO) = P(PT_NEXT)" in [ln.strip() for ln in _body("TakePlan")]
    base = [ln.strip() for ln in _body("SetBase")]
    assert "P(PT_CMD) = P(PT_GO)" in base and "P(PT_CMD) = CurPos" in base
    assert "Call SetBase(1)" in [ln.strip() for ln in _body("RunStream")]


def test_streaming_segments_are_checked_at_the_spec_s_wrist_limit_before_they_start():
    assert "code = CheckLineTarget(PT_PLAN, PT_PEND, WRIST_SINGULAR_DEG)" in [ln.strip() for ln in _body("NextSegment")]
    planner = [ln.strip() for ln in _body("PlannerTask")]
    assert planner.index("code = NextSegment") < planner.index("g_planCode = code")
    body = [ln.strip() for ln in _body("RunStream")]
    assert body.index("ElseIf g_goCode <> 0 Then") < body.index("Call MoveSegment")  # a refused plan never moves


def test_the_planner_task_is_started_and_the_motion_task_computes_nothing_between_two_segments():
    """Move … CP returns as the deceleration starts (ref. CP p250): between two segments the motion task only takes
    the planner's plan and issues the Move (review item 6)."""
    main = [ln.strip() for ln in _body("main")]
    assert "Xqt TASK_PLANNER, PlannerTask" in main
    heavy = ("PPls", "JRange", "NextSegment", "CheckLineTarget", "TwistRefusal", "TurnNext", "Cos(", "Sin(", "Atan")
    for function in ("RunStream", "TakePlan", "SetBase", "MoveSegment", "Reverses", "ApplyCartesian"):
        body = "\n".join(_body(function))
        assert not [h for h in heavy if h in body], f"{function} computes on the streaming critical path"
    assert "MemOn MB_REPLAN" in [ln.strip() for ln in _body("WriteVelocity")]  # a VEL wakes the planner
    assert "Wait MemSw(MB_REPLAN) = On" in [ln.strip() for ln in _body("PlannerTask")]


@pytest.mark.parametrize(
    "function, seq, writes",
    [("SetBase", "g_baseSeq", r"P\(PT_CMD\) ="), ("PlannerTask", "g_planSeq", r"(P\(PT_NEXT\)|g_planCode|g_planOf) =")],
)
def test_the_planner_s_shared_points_are_written_under_their_sequence_locks(function, seq, writes):
    """Each shared item has one writer, which makes its sequence number odd while writing (as g_velSeq)."""
    body = [ln.strip() for ln in _body(function)]
    bumps = [i for i, ln in enumerate(body) if ln == f"{seq} = {seq} + 1"][-2:]  # SetBase may first even it
    inside = [ln for ln in body if re.match(writes, ln)]
    assert inside and all(bumps[0] < body.index(ln) < bumps[1] for ln in inside)
    others = [f for f, (_, b) in _functions().items() if f != function and any(re.match(writes, x.strip()) for x in b)]
    assert set(others) <= {"InitProgram"}  # which sets them before any task starts


def test_rotation_led_segments_follow_the_twin_s_rule():
    from imuarm.sim.controller import ROTATION_ACCEL_RAD_S2

    body = [ln.strip() for ln in _body("MoveSegment")]
    assert "If w > 0 And (v < 0.1 Or w / ROT_ACCEL_DEG_S2 > v / a) Then" in body
    assert "Move P(PT_GO) ROT CP Till" in body and "Move P(PT_GO) CP Till" in body
    assert _define_number("ROT_ACCEL_DEG_S2") == pytest.approx(math.degrees(ROTATION_ACCEL_RAD_S2[0]))


def test_joint_segments_are_scaled_before_their_end_is_checked_and_timed_as_their_go_returns():
    """docs/controller-protocol.md §3.1: the rates are scaled by k (ScaleJointSegment) before the end is computed and
    checked, Speed and Accel follow from the scaled rate, and the joint segment clock reads Tmr after the Go."""
    body = [ln.strip() for ln in _body("NextJointSegment")]
    scale = body.index("k = ScaleJointSegment(Abs(g_qdCur(lead - 1)), vmax)")
    assert (
        scale < body.index("r = k * Abs(g_qdCur(lead - 1))") < body.index("tau = r / (acc / 100 * vmax / ACCEL_RAMP_S)")
    )
    assert body.index("g_jNext(j) = g_jCmd(j) + k * g_qdCur(j) * tau") < body.index(
        "code = JointLimitRefusal(ByRef g_jNext(), ByRef g_jNextPls())"
    )
    run = [ln.strip() for ln in _body("RunJointStream")]
    go = next(i for i, ln in enumerate(run) if ln.startswith("Go AglToPls(g_jNext(0)"))
    assert run.index("Call JointSegmentClock(issuedOnTime)") > go
    clock = [ln.strip() for ln in _body("JointSegmentClock")]
    assert "d = Tmr(SEG_TIMER) - g_jTau" in clock and "g_jExcess = g_jExcess + 0.5 * (d - g_jExcess)" in clock
    scaling = "\n".join(_body("ScaleJointSegment"))
    for cap in ("LOW_SPEED_CAP_PCT", "g_speedJ", "acc = JointSegmentAccel(r, vmax)", "If k < 1 Then"):
        assert cap in scaling
    # the Accel of every joint segment (scaled or not) is JointSegmentAccel's: in Power Low at most the cap
    assert "acc = JointSegmentAccel(r, vmax)" in body
    accel = [ln.strip() for ln in _body("JointSegmentAccel")]
    assert "If g_powerHigh = 0 And acc > LOW_ACCEL_CAP_PCT Then" in accel and "acc = LOW_ACCEL_CAP_PCT" in accel
    assert "g_jExcess = SS_EST_S" in [ln.strip() for ln in _body("InitProgram")]


def test_the_segment_length_and_the_power_low_caps_are_the_twin_s():
    from imuarm.sim.arm import POWER_LOW_CAPS
    from imuarm.sim.controller import T_SEG_S

    assert _define_number("T_SEG_S") == pytest.approx(T_SEG_S)
    c = POWER_LOW_CAPS
    assert _define_number("LOW_SPEEDS_CAP_MM_S") == pytest.approx(c.speeds_m_s * 1e3)
    assert _define_number("LOW_ACCELS_CAP_MM_S2") == pytest.approx(c.accels_m_s2 * 1e3)
    assert _define_number("LOW_SPEED_CAP_PCT") == pytest.approx(c.speed_frac * 100)
    assert _define_number("LOW_ACCEL_CAP_PCT") == pytest.approx(c.accel_frac * 100)
    assert _define_number("LOW_TCP_CAP_MM_S") == pytest.approx(c.tcp_m_s * 1e3)


def test_power_low_refuses_settings_above_its_caps_rather_than_clamping():
    speed = "\n".join(_body("CartesianCapRefusal"))
    assert "vcap = LOW_SPEEDS_CAP_MM_S" in speed and "acap = LOW_ACCELS_CAP_MM_S2" in speed
    assert "CartesianCapRefusal = E_SPEED_LIMIT" in speed
    speedj = "\n".join(_body("CmdSpeedJ"))
    assert "g_num(0) > LOW_SPEED_CAP_PCT" in speedj and "g_num(1) > LOW_ACCEL_CAP_PCT" in speedj
    assert "cap = LOW_SPEED_CAP_PCT" in "\n".join(_body("SweepPlan"))


def test_every_streamed_twist_is_checked_against_the_angular_and_flange_caps():
    twist = "TwistRefusal(g_vCur(0), g_vCur(1), g_vCur(2), g_vCur(3), g_vCur(4), g_vCur(5), PT_PLAN)"
    assert any(twist in ln for ln in _body("NextSegment"))
    assert sum("TwistRefusal(" in ln for ln in _body("CmdVel")) == 2
    assert any("LOW_ANGULAR_CAP_DEG_S" in ln for ln in _body("TwistRefusal"))


def test_a_connection_must_say_hello_before_anything_but_a_query():
    handle = "\n".join(_body("HandleLine"))
    assert 'g_greeted = 0 And g_cmd$ <> "HELLO" And g_cmd$ <> "STATUS" And g_cmd$ <> "TIME"' in handle
    assert "code = E_HELLO_FIRST" in handle
    assert "g_greeted = 1" in "\n".join(_body("CmdHello"))
    comm = [ln.strip() for ln in _body("CommTask")]
    assert comm.index("g_greeted = 0") < comm.index("OpenNet #201 As Server")


def test_lines_are_framed_by_the_program_and_an_over_long_one_is_dropped_to_its_lf():
    code = "\n".join(_body("CommTask") + _body("PollLine"))
    assert "Line Input" not in code and "Read #201, chunk$, n" in code
    take = "\n".join(_body("TakeLine"))
    assert "g_rxSkip = 1" in take and "g_line$ = Chr$(TOO_LONG_MARK)" in take
    comm = [ln.strip() for ln in _body("CommTask")]
    assert comm.index("Call LinkLost") < comm.index("Call SettleAfterLink") < len(comm) - 1


def test_the_watchdog_stops_streaming_with_reason_watchdog():
    body = "\n".join(_body("WatchdogTask"))
    assert "Tmr(WD_TIMER) > g_wdTimeout" in body and "RequestStop(SR_WATCHDOG)" in body
    # the timer is reset by every accepted VEL that streams
    assert "TmReset WD_TIMER" in [ln.strip() for ln in _body("CmdVel")]


def test_a_dropped_link_stops_the_arm_with_reason_link():
    assert "RequestStop(SR_LINK)" in "\n".join(_body("LinkLost"))
    assert "Call LinkLost" in "\n".join(_body("CommTask"))


def test_controller_errors_in_the_motion_task_map_to_error_state_and_code_40():
    body = [ln.strip() for ln in _body("MotionTask")]
    assert body[0] == "OnErr GoTo MotionErr"
    handler = body[body.index("MotionErr:") :]
    assert "g_error = E_FAULT" in handler and "g_state = ST_ERROR" in handler and "g_stopReason = SR_ERROR" in handler
    assert _define_number("E_FAULT") == 40


# ---- replies -------------------------------------------------------------------------------------------------


def _prints_to(port: int) -> list[tuple[str, str]]:
    return [
        (f, ln.strip()) for f, (_, body) in _functions().items() for ln in body if re.match(rf"\s*Print #{port}\b", ln)
    ]


def test_every_reply_on_the_command_port_starts_with_the_seq_and_ends_its_line():
    prints = _prints_to(201)
    assert len(prints) >= 4
    for function, (_, body) in _functions().items():
        at_line_start = True
        for ln in body:
            if not re.match(r"\s*Print #201\b", ln):
                continue
            text = ln.strip()
            assert text.endswith(","), f"{function}: Print #201 must end with ',' (CR LF is written out): {text}"
            exprs = _split_args(text[len("Print #201,") :].rstrip(","))
            if at_line_start:
                assert exprs[0] == "g_seq$", f"{function}: a reply line must start with the seq: {text}"
            at_line_start = exprs[-1] == "g_eol$"
        assert at_line_start, f"{function} leaves a reply line unfinished"


def test_the_only_writers_of_the_command_port_are_the_reply_functions():
    writers = {f for f, _ in _prints_to(201)}
    assert {"ReplyOk", "ReplyErr"} <= writers <= {"ReplyOk", "ReplyOk2", "ReplyErr", "CmdLogGet"}


def test_error_texts_contain_no_comma():
    literals = []
    for _, ln in _code_lines():
        for m in re.finditer(r"(?:ReplyErr\(\w+, |g_errText\$ = )(.*)$", ln):
            literals += re.findall(r'"([^"]*)"', m.group(1))
    assert literals
    with_comma = [s for s in literals if "," in s]
    assert not with_comma, f"ERR texts must not contain a comma (the field separator): {with_comma}"


# ---- SPEL+ structure ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(p.name for p in SPEL_DIR.glob("*.prg")))
def test_function_and_fend_are_balanced(name):
    depth, count = 0, 0
    for ln in _sources()[name]:
        if re.match(r"\s*Function\s+\w", ln):
            assert depth == 0, f"{name}: Function inside a Function: {ln}"
            depth, count = 1, count + 1
        elif re.match(r"\s*Fend\b", ln):
            assert depth == 1, f"{name}: Fend without Function"
            depth = 0
    assert depth == 0 and count > 0


@pytest.mark.parametrize("function", sorted(_functions()))
def test_blocks_are_balanced_and_every_if_is_a_block_if(function):
    stack: list[str] = []
    for ln in _body(function):
        s = ln.strip()
        if re.match(r"If\b", s):
            assert s.endswith(" Then"), f"{function}: single-line If (write the block form): {s}"
            stack.append("If")
        elif re.match(r"(ElseIf\b.*Then|Else)$", s):
            assert stack and stack[-1] == "If", f"{function}: {s} outside an If"
        elif s == "EndIf":
            assert stack and stack.pop() == "If", f"{function}: EndIf without If"
        elif re.match(r"Do\b", s):
            stack.append("Do")
        elif re.match(r"Loop\b", s):
            assert stack and stack.pop() == "Do", f"{function}: Loop without Do"
        elif re.match(r"For\b", s):
            stack.append("For")
        elif re.match(r"Next\b", s):
            assert stack and stack.pop() == "For", f"{function}: Next without For"
    assert not stack, f"{function}: unclosed {stack}"


@pytest.mark.parametrize("function", sorted(_functions()))
def test_no_loop_is_left_other_than_by_exit_do_or_exit_for(function):
    # leaving a loop by GoTo, Call or a return repeatedly is error 2020 (SPEL+ ref. Do...Loop, For...Next)
    depth = 0
    for ln in _body(function):
        s = ln.strip()
        if re.match(r"(Do|For)\b", s):
            depth += 1
        elif re.match(r"(Loop|Next)\b", s):
            depth -= 1
        elif depth > 0:
            assert not re.match(r"(Exit Function|GoTo|Return)\b", s), f"{function}: {s} inside a loop"


def test_every_called_or_started_function_exists():
    code = "\n".join(ln for _, ln in _code_lines())
    names = (
        set(re.findall(r"\bCall (\w+\$?)", code))
        | set(re.findall(r"\bXqt \w+, (\w+)", code))
        | set(re.findall(r"\bQuit (\w+)", code))
    )
    missing = sorted(n for n in names if n not in _functions())
    assert not missing, f"called but not defined: {missing}"


def test_every_handler_label_is_defined_where_it_is_used():
    for function, (_, body) in _functions().items():
        labels = {m.group(1) for ln in body for m in [re.match(r"(\w+):$", ln.strip())] if m}
        used = set(re.findall(r"\b(?:OnErr GoTo|EResume|GoTo) (\w+)", "\n".join(body))) - {"Next", "0"}
        assert used <= labels, f"{function}: labels used but not defined: {used - labels}"


def test_the_sources_are_plain_ascii():
    for f in list(SPEL_DIR.glob("*.prg")) + list(SPEL_DIR.glob("*.inc")):
        f.read_bytes().decode("ascii")  # raises on anything else


def test_define_lines_carry_no_comment():
    # whether SPEL+ strips a comment from a #define's text is unverified: keep them on their own lines
    for ln in (SPEL_DIR / "imuarm.inc").read_text(encoding="ascii").splitlines():
        if ln.startswith("#define"):
            assert "'" not in ln, ln


# ---- EPSON RC+ 5.0 limits (SPEL+ ref. B-2 "Precaution of EPSON RC+ 5.0 Compatibility") ---------------------


def _array_declarations() -> list[tuple[bool, str, str, int]]:
    """(is_global, type, name, elements) of every array declaration."""
    found = []
    for _, ln in _code_lines():
        m = re.match(r"\s*(Global\s+)?(String|Double|Real|Long|Integer|Boolean|Byte|Short)\s+(.*)$", ln)
        if not m:
            continue
        for decl in _split_args(m.group(3)):
            dm = re.match(r"(\w+\$?)\(([\d,\s]+)\)$", decl)
            if dm:
                elements = math.prod(int(d) + 1 for d in dm.group(2).split(","))
                found.append((bool(m.group(1)), m.group(2), dm.group(1), elements))
    return found


def test_arrays_fit_the_rc5_element_limits():
    decls = _array_declarations()
    assert any(g for g, *_ in decls)
    for is_global, kind, name, elements in decls:
        limit = {(True, False): 10_000, (True, True): 1_000, (False, False): 1_000, (False, True): 100}[
            (is_global, kind == "String")
        ]
        assert elements <= limit, f"{name}: {elements} elements, RC+ 5.0 allows {limit}"


def test_the_log_ring_holds_log_cap_entries():
    cap = int(_define_number("LOG_CAP"))
    logs = [e for g, _, n, e in _array_declarations() if g and n.startswith("g_log")]
    assert len(logs) == 7 and all(e == cap for e in logs)


def test_tcp_ports_timers_tasks_and_memory_bits_are_in_the_rc5_ranges():
    code = "\n".join(ln for _, ln in _code_lines())
    ports = {int(p) for p in re.findall(r"#(\d{3})\b", code)} | {
        int(p) for p in re.findall(r"(?:ChkNet|Lof)\((\d+)\)", code)
    }
    assert ports == {201, 202}
    assert all(201 <= p <= 208 for p in ports)
    timers = ("CLOCK", "WD_TIMER", "SEG_TIMER")
    assert all(0 <= _define_number(t) <= 15 for t in timers)
    assert len({_define_number(t) for t in timers}) == 3
    assert set(re.findall(r"\bTmr\((\w+)\)", code)) == set(timers)
    tasks = [_define_number(k) for k in _defines() if k.startswith("TASK_")]
    assert len(tasks) == len(set(tasks)) and all(2 <= t <= 16 for t in tasks)
    assert 0 <= _define_number("MB_STOP") <= 255


def test_no_command_newer_than_rc5_is_used():
    # listed as added in EPSON RC+ 6/7/8 (SPEL+ ref. Appendix C). The FmtStr statement is in RC+ 5 (B-2 p971);
    # the FmtStr$ function came with 7.1.0 (C-3 p988)
    newer = (
        "AbortMotion",
        "AvoidSingularity",
        "SingularityAngle",
        "SingularitySpeed",
        "SingularityDist",
        "SpeedFactor",
        "CP_Offset",
        "XYLimMode",
        "AutoLJM",
        "FmtStr$",
        "GetRobotInsideBox",
        "PerformMode",
        "SpeedRLimitation",
        "QPDecelS",
        "LimitTorque",
    )
    code = "\n".join(ln for _, ln in _code_lines())
    used = [w for w in newer if re.search(rf"\b{re.escape(w)}(?![\w$])", code)]
    assert not used


# ---- the gripper (spec §7) ---------------------------------------------------------------------------------------


def test_grip_switches_the_other_output_off_before_its_own_on():
    body = [ln.strip() for ln in _body("CmdGrip")]
    for first, then in (("Off GRIP_OUT_OPEN", "On GRIP_OUT_CLOSE"), ("Off GRIP_OUT_CLOSE", "On GRIP_OUT_OPEN")):
        assert body.index(first) + 1 == body.index(then)


def test_an_unconfirmed_grip_answers_41_and_enters_the_error_state():
    body = "\n".join(_body("ServiceGrip"))
    assert _define_number("E_GRIP") == 41 and "ReplyErr(E_GRIP" in body
    assert "g_state = ST_ERROR" in body and "g_error = E_GRIP" in body
    assert "Tmr(CLOCK) > g_gripDeadline" in body and "GRIP_TIMEOUT_S" in "\n".join(_body("CmdGrip"))


def test_a_pending_grip_is_held_like_a_wait():
    # CmdGrip hands its reply to the hold of Comm.prg (g_waitSeq$), and ServiceWait passes a GRIP on
    assert any("g_waitSeq$ = g_seq$" in ln for ln in _body("CmdGrip"))
    assert any("Call ServiceGrip" in ln for ln in _body("ServiceWait"))
