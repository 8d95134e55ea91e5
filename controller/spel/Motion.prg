' Motion.prg - the motion task (task 2): runs the mailbox's motion, or velocity streaming as Move ... CP segments.
' Every motion statement ends early when memory bit MB_STOP turns On: STOP, the watchdog and a lost link stop the
' arm mid-segment by setting it (RequestStop). Go and Move take the condition inline only as Till Sw(n) (SPEL+
' ref. Go, Move), so ArmStopCondition sets it with the Till statement (ref. Till: MemSw allowed) and every motion
' statement ends with a bare Till, which uses the current condition. Targets come from point variables, never Here,
' which would break the CP blend (SPEL+ ref. Here, "Use with CP").
#include "imuarm.inc"

' streaming: the planner's copy of the newest VEL, the velocity of the segment the motion task issues and the
' previous segment's (for the > 90 deg reversal check)
Global Double g_vCur(5)
Global Double g_vGo(5)
Global Double g_vPrev(5)
' joint streaming: the rates this segment uses and the previous segment's (deg/s), the commanded joints the next
' segment starts from and its end (deg), and the end's pulses (for the controller's own ranges)
Global Double g_qdCur(5)
Global Double g_qdPrev(5)
Global Double g_jCmd(5)
Global Double g_jNext(5)
Global Double g_jNextPls(5)
' the joint segment clock (JointSegmentClock): the measured excess of a joint segment's period over its tau (s; the
' segments are sized for it), the tau of the segment issued, and its rates as issued (scaled) and the previous
' segment's (deg/s)
Global Double g_jExcess
Global Double g_jTau
Global Double g_qdSeg(5)
Global Double g_qdSegPrev(5)

' ---- the planner's slot: P(PT_NEXT), its code and velocity, planned from the base P(PT_CMD). Two sequence locks
' (odd = being written, as g_velSeq), no SyncLock: the motion task alone writes the base and g_baseSeq, the planner
' alone the slot and g_planSeq; g_planOf is the g_baseSeq the slot was planned from (a plan for an older base is
' stale and never taken).
Global Long g_baseSeq
Global Long g_planSeq
Global Long g_planOf
Global Long g_planCode
Global Long g_goCode
Global Double g_planV(5)
' the planner's own errors (a SPEL+ error inside a plan): counted, the slot holds E_FAULT
Global Long g_planErrs
' the segment clock (SegmentClock): the measured period between two junctions (s; the planner sizes segments for
' it), and the |v| (mm/s), |w| (deg/s) of the segment that ran and of the one before it
Global Double g_segPeriod
Global Double g_segV
Global Double g_segW
Global Double g_segVPrev
Global Double g_segWPrev

Function MotionTask
    OnErr GoTo MotionErr
    Do
        If MemSw(MB_STOP) = On Then
            Call SettleStop
        ElseIf g_mbFull <> 0 Then
            Call RunQueued
        ElseIf g_velReq <> 0 And g_streamJ <> 0 Then
            Call RunJointStream
        ElseIf g_velReq <> 0 Then
            Call RunStream
        Else
            Call SettleIdle
            Wait 0.01
        EndIf
    Loop
MotionErr:
    ' A controller error during motion (limit or singularity mid-path, overspeed, servo ...): the controller
    ' has already stopped the arm, so the state is ERROR at once, code 40, stop reason ERROR.
    g_ctrlErr = Err
    g_velReq = 0
    g_mbFull = 0
    g_error = E_FAULT
    g_stopReason = SR_ERROR
    g_afterStop = ST_ERROR
    g_state = ST_ERROR
    MemOff MB_STOP
    EResume Next
Fend

' Ask the motion task to stop now: the running motion decelerates (Till), the mailbox and streaming end.
' Called by the comm task (STOP, VEL 0, link loss) and the watchdog task.
Function RequestStop(reason As Long)
    g_stopReason = reason
    g_velReq = 0
    g_mbFull = 0
    If g_error = 0 Then
        g_afterStop = ST_IDLE
    EndIf
    g_state = ST_STOPPING
    MemOn MB_STOP
Fend

' The stop bit is on: wait for rest, then release it; the state becomes IDLE (or ERROR after a fault).
Function SettleStop
    g_mbFull = 0
    g_velReq = 0
    Call WaitRest
    MemOff MB_STOP
    If g_state = ST_STOPPING Then
        g_state = g_afterStop
    EndIf
Fend

' Nothing to run: a finished motion or a fault's last segment ends the state once the arm is at rest.
Function SettleIdle
    If g_state = ST_MOVING Or g_state = ST_STOPPING Then
        If InPos And g_mbFull = 0 And g_velReq = 0 Then
            If g_state = ST_MOVING Then
                g_state = ST_IDLE
            Else
                g_state = g_afterStop
            EndIf
        EndIf
    EndIf
Fend

' The condition every bare Till of this task stops on. Set before each motion, not once: whether Motor On or
' Reset restores the power-on condition (Till Sw(0) = On, ref. Till) is not documented (README: to verify).
Function ArmStopCondition
    Till MemSw(MB_STOP) = On
Fend

' Wait until the arm is at rest (InPos), at most 5 s: a stop that never settles must not hang the task.
Function WaitRest
    Long n
    n = 0
    Do While Not InPos And n < 500
        Wait 0.01
        n = n + 1
    Loop
Fend

' Take the mailbox's motion (freeing the slot for the next one) and run it to its end, or to its
' deceleration start with CP, or until MB_STOP.
Function RunQueued
    Long kind, blend, i
    Double j(5)
    Call ArmStopCondition
    kind = g_mbKind
    blend = g_mbCP
    P(PT_TARGET) = P(PT_MBOX)
    For i = 0 To 5
        j(i) = g_mbJ(i)
    Next i
    g_mbFull = 0
    If g_state = ST_IDLE Then
        g_state = ST_MOVING
    EndIf
    If kind = MK_GOJ Then
        Call ApplyJoint(g_speedJ)
        Go AglToPls(j(0), j(1), j(2), j(3), j(4), j(5)) Till
    ElseIf kind = MK_SWEEP Then
        Call ApplyJoint(g_mbSpeedPct)
        Go AglToPls(j(0), j(1), j(2), j(3), j(4), j(5)) Till
    ElseIf kind = MK_GO Then
        Call ApplyJoint(g_speedJ)
        Go P(PT_TARGET) Till
    ElseIf blend <> 0 Then
        Call ApplyCartesian(g_speedS)
        Move P(PT_TARGET) CP Till
    Else
        Call ApplyCartesian(g_speedS)
        Move P(PT_TARGET) Till
    EndIf
Fend

' Speed and acceleration of the next Move (SpeedS, AccelS: mm/s, mm/s2; SpeedS takes 0.1 .. 2000).
Function ApplyCartesian(mmS As Double)
    If mmS < 0.1 Then
        mmS = 0.1
    EndIf
    SpeedS mmS
    AccelS g_accelS, g_decelS
Fend

' Speed and acceleration of the next Go (Speed, Accel: whole percent 1 .. 100).
Function ApplyJoint(pct As Double)
    Speed WholePct(pct)
    Accel WholePct(g_accelJ), WholePct(g_decelJ)
Fend

Function WholePct(x As Double) As Long
    Long pc
    pc = FloorL(x + 0.5)
    If pc < 1 Then
        pc = 1
    ElseIf pc > 100 Then
        pc = 100
    EndIf
    WholePct = pc
Fend

' Velocity streaming (spec sec. 3): segments of T_SEG_S from the commanded target P(PT_CMD). The planner task
' (PlannerTask) keeps the next segment's end P(PT_NEXT) computed and checked from the newest VEL while the running
' segment moves, so that at each junction - when Move ... CP returns, as the deceleration starts (ref. CP) - this
' task only takes the plan and issues the Move: no PPls, JRange or trigonometry between two segments. A plan
' refused at a limit is not started: the running segment decelerates to rest at the last good target. Ends when
' streaming is switched off or MB_STOP is set.
Function RunStream
    Long got, i, onTime, issuedOnTime
    Call ArmStopCondition
    Call SetBase(1)
    For i = 0 To 5
        g_vPrev(i) = 0
    Next i
    onTime = 0
    g_segV = -1
    g_segW = -1
    Do While g_velReq <> 0 And MemSw(MB_STOP) = Off
        got = TakePlan
        If got = 0 Then
            ' only before the first segment (or a planner that fell behind): the plan is a few ms away
            Wait 0.01
            onTime = 0
        ElseIf g_goCode <> 0 Then
            g_error = g_goCode
            g_stopReason = ReasonOfCode(g_goCode)
            g_afterStop = ST_ERROR
            g_velReq = 0
            g_state = ST_STOPPING
            Exit Do
        Else
            If Reverses Then
                ' a CP blend cannot reverse: let the running segment end at rest first
                WaitPos
                onTime = 0
            EndIf
            issuedOnTime = onTime
            Call MoveSegment
            If MemSw(MB_STOP) = Off Then
                Call SegmentClock(issuedOnTime)
            EndIf
            onTime = 1
            For i = 0 To 5
                g_vPrev(i) = g_vGo(i)
            Next i
        EndIf
    Loop
Fend

' (motion task) The segment clock, as a streaming segment's Move returns (its junction): the time since the last
' junction is that segment's period, if it was issued at that junction without waiting (onTime) and ran at the
' rates of the one before it (a slower segment starts later: its period says nothing of the statement start). A
' clean period, clamped to T_SEG_S .. 2 T_SEG_S, moves g_segPeriod half-way to it. Tmr resolves 1 ms (ref. Tmr).
Function SegmentClock(onTime As Long)
    Double d
    d = Tmr(SEG_TIMER)
    TmReset SEG_TIMER
    If onTime <> 0 And Abs(g_segV - g_segVPrev) <= 0.05 * g_segV And Abs(g_segW - g_segWPrev) <= 0.05 * g_segW Then
        If d < T_SEG_S Then
            d = T_SEG_S
        ElseIf d > 2 * T_SEG_S Then
            d = 2 * T_SEG_S
        EndIf
        g_segPeriod = g_segPeriod + 0.5 * (d - g_segPeriod)
    EndIf
Fend

' (planner task) k >= 1: the segment is sized for the period it really takes. A segment of k v T_SEG_S at SpeedS
' k |v| cruises T_SEG_S and the next starts a statement start later, so over the measured period g_segPeriod it
' moves at k |v| T_SEG_S / g_segPeriod on average: k = g_segPeriod / T_SEG_S gives |v|. The SPEED speed stays the
' hard cap on k |v|, the angular cap on k |w|, and a scaled twist the flange cap refuses (TwistRefusal) is not
' scaled. g_vCur becomes k times the VEL.
Function ScaleSegment
    Double k, v, w, wcap
    Long i
    k = g_segPeriod / T_SEG_S
    v = Sqr(g_vCur(0) * g_vCur(0) + g_vCur(1) * g_vCur(1) + g_vCur(2) * g_vCur(2))
    w = Sqr(g_vCur(3) * g_vCur(3) + g_vCur(4) * g_vCur(4) + g_vCur(5) * g_vCur(5))
    If v > 0 And k * v > g_speedS Then
        k = g_speedS / v
    EndIf
    wcap = LOW_ANGULAR_CAP_DEG_S
    If g_powerHigh <> 0 Then
        wcap = HIGH_ANGULAR_CAP_DEG_S
    EndIf
    If w > 0 And k * w > wcap Then
        k = wcap / w
    EndIf
    If k > 1 Then
        If TwistRefusal(k * g_vCur(0), k * g_vCur(1), k * g_vCur(2), k * g_vCur(3), k * g_vCur(4), k * g_vCur(5), PT_PLAN) = 0 Then
            For i = 0 To 5
                g_vCur(i) = k * g_vCur(i)
            Next i
        EndIf
    EndIf
Fend

' (motion task) The base the planner plans from: the arm's commanded position when streaming starts (fromHere 1),
' else the end of the segment just taken; under g_baseSeq, then the planner is woken.
Function SetBase(fromHere As Long)
    If g_baseSeq Mod 2 <> 0 Then
        ' a motion task quit mid-write (MOTOR,OFF) left it odd: even again first
        g_baseSeq = g_baseSeq + 1
    EndIf
    g_baseSeq = g_baseSeq + 1
    If fromHere = 1 Then
        P(PT_CMD) = CurPos
    Else
        P(PT_CMD) = P(PT_GO)
    EndIf
    g_baseSeq = g_baseSeq + 1
    MemOn MB_REPLAN
Fend

' (motion task) Take the planner's plan if it was made from the current base: P(PT_GO) = P(PT_NEXT), g_vGo,
' g_goCode, copied while the planner is not writing them; a good plan's end becomes the next base. 1 if taken.
Function TakePlan As Long
    Long s1, s2, i, done, got
    done = 0
    got = 0
    Do While done = 0
        s1 = g_planSeq
        P(PT_GO) = P(PT_NEXT)
        g_goCode = g_planCode
        For i = 0 To 5
            g_vGo(i) = g_planV(i)
        Next i
        got = 0
        If g_planOf = g_baseSeq Then
            got = 1
        EndIf
        s2 = g_planSeq
        If s1 = s2 And (s1 Mod 2) = 0 Then
            done = 1
        EndIf
    Loop
    If got = 1 And g_goCode = 0 Then
        Call SetBase(0)
    EndIf
    TakePlan = got
Fend

' The planner task (TASK_PLANNER): whenever a VEL arrives (WriteVelocity) or the motion task set a new base
' (SetBase), plan the segment after the base P(PT_CMD) with the newest VEL, and publish it unless the base moved
' on meanwhile (then plan again). It never moves the arm; what it computes (PPls, JRange, limits, trigonometry:
' NextSegment) is off the motion task's path between two Moves.
Function PlannerTask
    Long planFrom, code, i
    OnErr GoTo PlanErr
    Do
        Wait MemSw(MB_REPLAN) = On
        MemOff MB_REPLAN
        If g_velReq <> 0 And g_streamJ = 0 Then
            Call ReadVelocity
            planFrom = ReadBase
            code = NextSegment
            If planFrom = g_baseSeq Then
                g_planSeq = g_planSeq + 1
                P(PT_NEXT) = P(PT_PEND)
                g_planCode = code
                For i = 0 To 5
                    g_planV(i) = g_vCur(i)
                Next i
                g_planOf = planFrom
                g_planSeq = g_planSeq + 1
            Else
                MemOn MB_REPLAN
            EndIf
        EndIf
    Loop
PlanErr:
    ' A SPEL+ error inside a plan (an IK error in PPls, say): EResume Next resumes after the statement that called
    ' the failing function (ref. EResume), so the plan is published with code 40 and the motion task ends
    ' streaming at the last good target; the planner carries on.
    g_planErrs = g_planErrs + 1
    code = E_FAULT
    EResume Next
Fend

' (planner task) P(PT_PLAN) = the base P(PT_CMD), copied while the motion task is not writing it; its g_baseSeq.
Function ReadBase As Long
    Long s1, s2, done
    done = 0
    Do While done = 0
        s1 = g_baseSeq
        P(PT_PLAN) = P(PT_CMD)
        s2 = g_baseSeq
        If s1 = s2 And (s1 Mod 2) = 0 Then
            done = 1
        EndIf
    Loop
    ReadBase = s1
Fend

' One segment to P(PT_GO). Rotation-led (ROT: SpeedR = |w| and AccelR set the timing) when it turns and the
' rotation's ramp is the longer, |w| / AccelR > |v| / AccelS, or |v| is below SpeedS's minimum of 0.1 mm/s: Move
' refuses an orientation-only change without ROT (SPEL+ ref. Move), and a SpeedS raised to 0.1 would shorten the
' segment while its turn stays the same (overspeed on the wrist). Otherwise SpeedS = |v| leads and the rotation
' follows in the same time. The virtual controller's rotation_led decides the same way.
Function MoveSegment
    Double v, w, a
    v = Sqr(g_vGo(0) * g_vGo(0) + g_vGo(1) * g_vGo(1) + g_vGo(2) * g_vGo(2))
    w = Sqr(g_vGo(3) * g_vGo(3) + g_vGo(4) * g_vGo(4) + g_vGo(5) * g_vGo(5))
    g_segVPrev = g_segV
    g_segWPrev = g_segW
    g_segV = v
    g_segW = w
    a = g_accelS
    If g_decelS < a Then
        a = g_decelS
    EndIf
    If w > 0 And (v < 0.1 Or w / ROT_ACCEL_DEG_S2 > v / a) Then
        If w < 0.1 Then
            w = 0.1
        EndIf
        SpeedR w
        AccelR ROT_ACCEL_DEG_S2, ROT_ACCEL_DEG_S2
        Move P(PT_GO) ROT CP Till
    Else
        Call ApplyCartesian(v)
        Move P(PT_GO) CP Till
    EndIf
Fend

' True if the new velocity turns by more than 90 deg from the last segment's (translation, else rotation).
Function Reverses As Boolean
    Double dt, dr
    dt = g_vGo(0) * g_vPrev(0) + g_vGo(1) * g_vPrev(1) + g_vGo(2) * g_vPrev(2)
    dr = g_vGo(3) * g_vPrev(3) + g_vGo(4) * g_vPrev(4) + g_vGo(5) * g_vPrev(5)
    Reverses = (dt < 0 Or dr < 0)
Fend

' g_vCur = g_vel, copied while the comm task is not writing it (sequence lock: odd = writing).
Function ReadVelocity
    Long s1, s2, i, done
    done = 0
    Do While done = 0
        s1 = g_velSeq
        For i = 0 To 5
            g_vCur(i) = g_vel(i)
        Next i
        s2 = g_velSeq
        If s1 = s2 And (s1 Mod 2) = 0 Then
            done = 1
        EndIf
    Loop
Fend

' (planner task) P(PT_PEND) = the base P(PT_PLAN) moved by k v T_seg and turned by k w T_seg about the base axes
' (k from ScaleSegment); 0 or the ERR code of the limit it would cross. The VEL's twist caps are checked again here:
' VEL checked them from the orientation of its time, which the running segment may since have turned.
Function NextSegment As Long
    Long code
    P(PT_PEND) = P(PT_PLAN)
    code = TwistRefusal(g_vCur(0), g_vCur(1), g_vCur(2), g_vCur(3), g_vCur(4), g_vCur(5), PT_PLAN)
    If code = 0 Then
        ' sized for the measured segment period: g_vCur = k VEL (ScaleSegment), the plan's velocity
        Call ScaleSegment
        CX(P(PT_PEND)) = CX(P(PT_PLAN)) + g_vCur(0) * T_SEG_S
        CY(P(PT_PEND)) = CY(P(PT_PLAN)) + g_vCur(1) * T_SEG_S
        CZ(P(PT_PEND)) = CZ(P(PT_PLAN)) + g_vCur(2) * T_SEG_S
        If g_vCur(3) <> 0 Or g_vCur(4) <> 0 Or g_vCur(5) <> 0 Then
            Call TurnNext
        EndIf
        code = CheckLineTarget(PT_PLAN, PT_PEND, WRIST_SINGULAR_DEG)
    EndIf
    NextSegment = code
Fend

' Turn P(PT_PEND)'s orientation by the angle |w| T_seg about the base-frame axis w / |w|:
'   R = Rz(U) Ry(V) Rx(W) (docs/kinematics.md sec. 4);  R' = Rot(k, a) R  (Rodrigues);  R' -> U, V, W.
Function TurnNext
    Double n, kx, ky, kz, a, c, s, t, u, v, w, cosU, sinU, cosV, sinV, cosW, sinW
    Double r00, r10, r20, r01, r11, r21, r02, r12, r22
    Double n00, n10, n20, n01, n11, n21, n22, h
    n = Sqr(g_vCur(3) * g_vCur(3) + g_vCur(4) * g_vCur(4) + g_vCur(5) * g_vCur(5))
    kx = g_vCur(3) / n
    ky = g_vCur(4) / n
    kz = g_vCur(5) / n
    a = DegToRad(n * T_SEG_S)
    c = Cos(a)
    s = Sin(a)
    t = 1 - c
    u = CU(P(PT_PEND))
    v = CV(P(PT_PEND))
    w = CW(P(PT_PEND))
    cosU = Cos(DegToRad(u))
    sinU = Sin(DegToRad(u))
    cosV = Cos(DegToRad(v))
    sinV = Sin(DegToRad(v))
    cosW = Cos(DegToRad(w))
    sinW = Sin(DegToRad(w))
    ' R = Rz(U) Ry(V) Rx(W)
    r00 = cosU * cosV
    r10 = sinU * cosV
    r20 = -sinV
    r01 = cosU * sinV * sinW - sinU * cosW
    r11 = sinU * sinV * sinW + cosU * cosW
    r21 = cosV * sinW
    r02 = cosU * sinV * cosW + sinU * sinW
    r12 = sinU * sinV * cosW - cosU * sinW
    r22 = cosV * cosW
    ' N = Q R with Q = c I + s [k]x + t k k^T (only the entries the extraction needs)
    n00 = (c + t * kx * kx) * r00 + (t * kx * ky - s * kz) * r10 + (t * kx * kz + s * ky) * r20
    n10 = (t * kx * ky + s * kz) * r00 + (c + t * ky * ky) * r10 + (t * ky * kz - s * kx) * r20
    n20 = (t * kx * kz - s * ky) * r00 + (t * ky * kz + s * kx) * r10 + (c + t * kz * kz) * r20
    n01 = (c + t * kx * kx) * r01 + (t * kx * ky - s * kz) * r11 + (t * kx * kz + s * ky) * r21
    n11 = (t * kx * ky + s * kz) * r01 + (c + t * ky * ky) * r11 + (t * ky * kz - s * kx) * r21
    n21 = (t * kx * kz - s * ky) * r01 + (t * ky * kz + s * kx) * r11 + (c + t * kz * kz) * r21
    n22 = (t * kx * kz - s * ky) * r02 + (t * ky * kz + s * kx) * r12 + (c + t * kz * kz) * r22
    ' V = atan2(-n20, hypot(n00, n10)); U = atan2(n10, n00); W = atan2(n21, n22); at V = +-90 deg: W = 0
    h = Sqr(n00 * n00 + n10 * n10)
    CV(P(PT_PEND)) = Ang2(-n20, h)
    If h > 0.000001 Then
        CU(P(PT_PEND)) = Near(Ang2(n10, n00), u)
        CW(P(PT_PEND)) = Near(Ang2(n21, n22), w)
    Else
        CU(P(PT_PEND)) = Near(Ang2(-n01, n11), u)
        CW(P(PT_PEND)) = 0
    EndIf
Fend

' atan2(y, x) in degrees. SPEL+ Atan2 takes (X, Y) in that order (SPEL+ ref. Atan2).
Function Ang2(y As Double, x As Double) As Double
    Ang2 = RadToDeg(Atan2(x, y))
Fend

' The angle a + k 360 nearest to ref, so that U and W do not jump by a turn between segments.
Function Near(a As Double, ref As Double) As Double
    Do While a - ref > 180
        a = a - 360
    Loop
    Do While ref - a > 180
        a = a + 360
    Loop
    Near = a
Fend

' Joint-velocity streaming (spec sec. 3.1), parallel to RunStream: Go ... CP segments from the commanded joints
' g_jCmd (seeded from Agl at rest, then only ever the last segment's end), each checked before it starts. SPEL+
' blends two PTP motions under CP (ref. CP p250). A segment beyond a limit is not started (as for VEL). The joint
' segment clock times each segment as its Go returns (JointSegmentClock).
Function RunJointStream
    Long code, i, onTime, issuedOnTime
    Call ArmStopCondition
    For i = 0 To 5
        g_jCmd(i) = Agl(i + 1)
        g_qdPrev(i) = 0
        g_qdSeg(i) = 0
    Next i
    onTime = 0
    Do While g_velReq <> 0 And MemSw(MB_STOP) = Off
        Call ReadJointVelocity
        If JointReverses Then
            ' a blend cannot reverse: let the running segment end at rest first
            WaitPos
            onTime = 0
        EndIf
        code = NextJointSegment
        If code <> 0 Then
            g_error = code
            g_stopReason = ReasonOfCode(code)
            g_afterStop = ST_ERROR
            g_velReq = 0
            g_state = ST_STOPPING
            Exit Do
        EndIf
        issuedOnTime = onTime
        Go AglToPls(g_jNext(0), g_jNext(1), g_jNext(2), g_jNext(3), g_jNext(4), g_jNext(5)) CP Till
        If MemSw(MB_STOP) = Off Then
            Call JointSegmentClock(issuedOnTime)
        EndIf
        onTime = 1
        For i = 0 To 5
            g_jCmd(i) = g_jNext(i)
            g_qdPrev(i) = g_qdCur(i)
        Next i
    Loop
Fend

' (motion task) The joint segment clock, as a joint segment's Go returns (its junction), as SegmentClock: the time
' since the last junction is that segment's tau plus the excess (the statement start, and the planning between two
' Go), if the segment was issued at that junction without waiting (onTime) and ran within 5 % of the rates of the one
' before it. A clean excess, clamped to 0 .. T_SEG_S, moves g_jExcess half-way to it. Tmr resolves 1 ms (ref. Tmr).
Function JointSegmentClock(onTime As Long)
    Double d, dd, nn
    Long i
    d = Tmr(SEG_TIMER) - g_jTau
    TmReset SEG_TIMER
    dd = 0
    nn = 0
    For i = 0 To 5
        dd = dd + (g_qdSeg(i) - g_qdSegPrev(i)) * (g_qdSeg(i) - g_qdSegPrev(i))
        nn = nn + g_qdSeg(i) * g_qdSeg(i)
    Next i
    If onTime <> 0 And dd <= 0.0025 * nn Then
        If d < 0 Then
            d = 0
        ElseIf d > T_SEG_S Then
            d = T_SEG_S
        EndIf
        g_jExcess = g_jExcess + 0.5 * (d - g_jExcess)
    EndIf
Fend

' k >= 1 for the lead joint's rate r (maximum vmax): the joint segment sized for the period it really takes. A segment
' of qd tau peaks at r as it starts to decelerate and the next starts g_jExcess later, so over its period it moves at
' r tau / (tau + g_jExcess) on average: k = (tau + g_jExcess) / tau gives r. k r stays within the power mode's joint
' cap and the SPEEDJ speed (percents of each joint's maximum: the lead joint binds); its Accel is held within Power
' Low's cap by JointSegmentAccel (a longer segment, not a refusal). The virtual controller's joint_segment_scale.
Function ScaleJointSegment(r As Double, vmax As Double) As Double
    Double k, tau, cap
    Long acc
    If r <= 0 Then
        ScaleJointSegment = 1
        Exit Function
    EndIf
    acc = JointSegmentAccel(r, vmax)
    tau = r / (acc / 100 * vmax / ACCEL_RAMP_S)
    k = (tau + g_jExcess) / tau
    cap = 100
    If g_powerHigh = 0 Then
        cap = LOW_SPEED_CAP_PCT
    EndIf
    If g_speedJ < cap Then
        cap = g_speedJ
    EndIf
    cap = cap / 100 * vmax
    If k * r > cap Then
        k = cap / r
    EndIf
    If k < 1 Then
        k = 1
    EndIf
    ScaleJointSegment = k
Fend

' Accel (= Decel) of an acceleration-led joint segment whose lead joint (maximum vmax) peaks at r: the whole percent
' that ramps to r in about T_SEG_S, at most Power Low's Accel cap in Power Low (spec sec. 6: the program never sets
' more than the cap). Held at the cap, the ramp, and the segment tau = r / a, are longer than T_SEG_S: the rate is
' still r, a new VELJ takes longer to act.
Function JointSegmentAccel(r As Double, vmax As Double) As Long
    Long acc
    acc = WholePct(100 * r * ACCEL_RAMP_S / (T_SEG_S * vmax))
    If g_powerHigh = 0 And acc > LOW_ACCEL_CAP_PCT Then
        acc = LOW_ACCEL_CAP_PCT
    EndIf
    JointSegmentAccel = acc
Fend

' True if the new joint rates turn by more than 90 deg (in joint space) from the last segment's.
Function JointReverses As Boolean
    Double d
    Long i
    d = 0
    For i = 0 To 5
        d = d + g_qdCur(i) * g_qdPrev(i)
    Next i
    JointReverses = (d < 0)
Fend

' g_qdCur = g_velJ, copied while the comm task is not writing it (the g_velSeq lock, as ReadVelocity).
Function ReadJointVelocity
    Long s1, s2, i, done
    done = 0
    Do While done = 0
        s1 = g_velSeq
        For i = 0 To 5
            g_qdCur(i) = g_velJ(i)
        Next i
        s2 = g_velSeq
        If s1 = s2 And (s1 Mod 2) = 0 Then
            done = 1
        EndIf
    Loop
Fend

' The next segment of the rates g_qdCur, acceleration-led (spec sec. 3.1): Speed and Accel take whole percent
' (ref. Speed, Accel), so a segment cannot cruise at any rate. With the lead joint (the largest rate / maximum) at
' r: Accel = Decel = A % (whole), a = A % of vmax / ACCEL_RAMP_S, so that the ramp to r takes about T_SEG_S; Speed
' above r; the end g_jNext = g_jCmd + qd r / a. The segment is a triangle peaking at r as it starts to decelerate,
' where the next one blends in a statement start later: the rates are scaled by k (ScaleJointSegment), Speed, Accel
' and tau follow from the scaled lead rate k r, and the end is g_jCmd + k qd tau. Sets Speed and Accel; returns 0 or
' the ERR code of the limit the end would cross: joint limits (30), the wrist singularity (34), the TCP outside the
' box (31).
Function NextJointSegment As Long
    Long j, lead, spd, acc, code
    Double ratio, best, r, vmax, tau, k
    best = -1
    lead = 1
    For j = 1 To 6
        ratio = Abs(g_qdCur(j - 1)) / JointVmax(j)
        If ratio > best Then
            best = ratio
            lead = j
        EndIf
    Next j
    vmax = JointVmax(lead)
    k = ScaleJointSegment(Abs(g_qdCur(lead - 1)), vmax)
    r = k * Abs(g_qdCur(lead - 1))
    spd = WholePct(-FloorL(-(100 * r / vmax - 0.000000001)))
    acc = JointSegmentAccel(r, vmax)
    tau = r / (acc / 100 * vmax / ACCEL_RAMP_S)
    For j = 0 To 5
        g_jNext(j) = g_jCmd(j) + k * g_qdCur(j) * tau
        g_jNextPls(j) = g_pls0(j) + g_jNext(j) * g_ppd(j)
    Next j
    code = JointLimitRefusal(ByRef g_jNext(), ByRef g_jNextPls())
    If code = 0 And Abs(g_jNext(4)) < WRIST_SINGULAR_DEG Then
        g_errText$ = "the segment would end at the wrist singularity (|J5| below " + Fmt3$(WRIST_SINGULAR_DEG) + " deg)"
        code = E_SINGULARITY
    EndIf
    If code = 0 Then
        P(PT_JNEXT) = JA(g_jNext(0), g_jNext(1), g_jNext(2), g_jNext(3), g_jNext(4), g_jNext(5))
        code = WorkspaceRefusal(CX(P(PT_JNEXT)), CY(P(PT_JNEXT)), CZ(P(PT_JNEXT)))
    EndIf
    If code = 0 Then
        Speed spd
        Accel acc, acc
        g_jTau = tau
        For j = 0 To 5
            g_qdSegPrev(j) = g_qdSeg(j)
            g_qdSeg(j) = k * g_qdCur(j)
        Next j
    EndIf
    NextJointSegment = code
Fend

' The stop reason of a limit code (as the virtual controller maps them).
Function ReasonOfCode(code As Long) As Long
    If code = E_WORKSPACE Then
        ReasonOfCode = SR_WORKSPACE
    ElseIf code = E_SINGULARITY Then
        ReasonOfCode = SR_SINGULARITY
    ElseIf code = E_JOINT_LIMIT Or code = E_UNREACHABLE Or code = E_SPEED_LIMIT Then
        ReasonOfCode = SR_LIMIT
    Else
        ReasonOfCode = SR_ERROR
    EndIf
Fend
