' Main.prg - imuarm controller program for the Epson RC180 (EPSON RC+ 5.x): shared state, start-up, tasks.
' It serves docs/controller-protocol.md; imuarm.sim.controller is its twin. Task layout (README.md):
'   task 1 main (starts the others)  task 2 MotionTask   task 3 MonitorTask (#202)
'   task 4 WatchdogTask              task 5 LoggerTask   task 6 CommTask (#201)
'   task 7 PlannerTask (the next streaming segment, Motion.prg)
#include "imuarm.inc"

' ---- arm state, owned as README.md "Who writes what" says ------------------------------------------------------------
Global Long g_state
Global Long g_error
Global Long g_stopReason
' the state once the arm is at rest after STOPPING: ST_IDLE, or ST_ERROR after a fault
Global Long g_afterStop
' the last SPEL+ error number of a controller fault (0 = none); RESET then runs SPEL+ Reset
Global Long g_ctrlErr

' ---- settings (spec sec. 6); the motion task applies them before every motion ---------------------------------------
Global Long g_powerHigh
Global Double g_speedS, g_accelS, g_decelS
Global Double g_speedJ, g_accelJ, g_decelJ
Global Double g_wdTimeout
' workspace box xmin, xmax, ymin, ymax, zmin, zmax (mm) and the tool offset x, y, z (mm)
Global Double g_ws(5)
Global Double g_tool(2)

' ---- the one-slot mailbox: comm task writes, then sets g_mbFull; motion task copies, then clears it ------------------
Global Long g_mbFull
Global Long g_mbKind
Global Long g_mbCP
' joint targets (GOJ, SWEEP, deg) and the SWEEP speed (% of the joint maximum)
Global Double g_mbJ(5)
Global Double g_mbSpeedPct

' ---- velocity streaming: comm task writes g_vel under the g_velSeq sequence lock (odd = being written) --------------
' (the time since the last VEL is timer WD_TIMER, reset by each VEL)
Global Long g_velReq
Global Long g_velSeq
' vx, vy, vz (mm/s), wx, wy, wz (deg/s) in the base frame
Global Double g_vel(5)
' joint-velocity streaming (VELJ, spec sec. 3.1): the joint rates (deg/s) under the same lock; g_streamJ 1 while
' the stream is VELJ's (set by the comm task when streaming starts)
Global Double g_velJ(5)
Global Long g_streamJ

' CR LF: replies end with it explicitly, whatever SetNet's terminator
Global String g_eol$

Function main
    Call InitProgram
    ' Only the motion task is Normal: it must pause with the safeguard and Pause. The others are NoPause (ref.
    ' Xqt, Pause): the watchdog and a dropped link must still stop streaming while the arm is paused, and the
    ' monitor and the command port keep answering.
    Xqt TASK_MOTION, MotionTask
    ' the planner serves the motion task only: Normal, so it pauses with it
    Xqt TASK_PLANNER, PlannerTask
    Xqt TASK_MONITOR, MonitorTask, NoPause
    Xqt TASK_WATCHDOG, WatchdogTask, NoPause
    Xqt TASK_LOGGER, LoggerTask, NoPause
    Xqt TASK_COMM, CommTask, NoPause
    ' main has nothing more to do; it stays, so that the program keeps its first task
    Do
        Wait 1
    Loop
Fend

' Start-up: the protocol's defaults, Power Low, Tool 0, the clock, and the state the motors are in.
Function InitProgram
    TmReset CLOCK
    g_eol$ = Chr$(13) + Chr$(10)
    MemOff MB_STOP
    Power Low
    Call ResetSettings
    g_wdTimeout = DEF_WATCHDOG_S
    Call ResetWorkspace
    Call ResetTool
    g_error = 0
    g_ctrlErr = 0
    g_stopReason = SR_NONE
    g_afterStop = ST_IDLE
    g_mbFull = 0
    g_velReq = 0
    g_velSeq = 0
    g_baseSeq = 0
    g_planSeq = 0
    g_planOf = -1
    g_segPeriod = T_SEG_S + SS_EST_S
    g_jExcess = SS_EST_S
    MemOff MB_REPLAN
    g_streamJ = 0
    Call InitLog
    Call InitJointScale
    If Motor = On Then
        g_state = ST_IDLE
    Else
        g_state = ST_OFF
    EndIf
Fend

' The defaults that SPEL+ Motor On and Power Low restore: Power Low, SPEED and SPEEDJ of spec sec. 6.
Function ResetSettings
    g_powerHigh = 0
    g_speedS = DEF_SPEED_MM_S
    g_accelS = DEF_ACCEL_MM_S2
    g_decelS = DEF_DECEL_MM_S2
    g_speedJ = DEF_SPEEDJ_PCT
    g_accelJ = DEF_ACCELJ_PCT
    g_decelJ = DEF_DECELJ_PCT
Fend

Function ResetWorkspace
    g_ws(0) = WS_XMIN
    g_ws(1) = WS_XMAX
    g_ws(2) = WS_YMIN
    g_ws(3) = WS_YMAX
    g_ws(4) = WS_ZMIN
    g_ws(5) = WS_ZMAX
Fend

' Tool 0 is the flange (Epson Tool 0); TOOL selects Tool 1 with the offset.
Function ResetTool
    g_tool(0) = 0
    g_tool(1) = 0
    g_tool(2) = 0
    Tool 0
Fend
