' Monitor.prg - the monitor port #202 (task 3): one MON line every 10 ms to the observer (spec sec. 5).
' MON,<t>,<state>,<j1>..<j6>,<x>,<y>,<z>,<u>,<v>,<w>,<vx>,<vy>,<vz>,<power>,<error code>,<stop reason>
' with the measured TCP velocity. A SPEL+ port takes one connection, so the RC180 serves one observer.
#include "imuarm.inc"

Global Long g_monErr
' the previous sample of the measured TCP position, for the measured velocity
Global Double g_monT, g_monX, g_monY, g_monZ

Function MonitorTask
    OnErr GoTo MonErr
    SetNet #202, PC_HOST, MON_TCP_PORT, LF, NONE, MON_NET_TIMEOUT_S
    Do
        g_monErr = 0
        g_monT = 0
        OpenNet #202 As Server
        WaitNet #202
        Do
            If ChkNet(202) < 0 Or g_monErr <> 0 Then
                Exit Do
            EndIf
            Call DiscardInput
            Call SendMonLine
            Wait 0.01
        Loop
        CloseNet #202
        Wait 0.1
    Loop
MonErr:
    ' a send that timed out (slow observer) or a vanished peer: drop the observer, listen again
    g_monErr = Err
    EResume Next
Fend

' Observers send nothing; whatever they send is read and dropped so it cannot fill the buffer.
Function DiscardInput
    Long n
    String junk$
    n = ChkNet(202)
    If n > 0 Then
        If n > 200 Then
            n = 200
        EndIf
        Read #202, junk$, n
    EndIf
Fend

Function SendMonLine
    String a$, b$
    Double t, x, y, z, dt, vx, vy, vz
    t = Tmr(CLOCK)
    P(PT_MON) = RealPos
    x = CX(P(PT_MON))
    y = CY(P(PT_MON))
    z = CZ(P(PT_MON))
    vx = 0
    vy = 0
    vz = 0
    dt = t - g_monT
    If g_monT > 0 And dt > 0.001 Then
        vx = (x - g_monX) / dt
        vy = (y - g_monY) / dt
        vz = (z - g_monZ) / dt
    EndIf
    g_monT = t
    g_monX = x
    g_monY = y
    g_monZ = z
    a$ = "MON," + Fmt3$(t) + "," + StateName$(g_state) + JointsText$
    b$ = "," + Fmt3$(x) + "," + Fmt3$(y) + "," + Fmt3$(z) + "," + Fmt3$(CU(P(PT_MON))) + "," + Fmt3$(CV(P(PT_MON))) + "," + Fmt3$(CW(P(PT_MON)))
    b$ = b$ + "," + Fmt3$(vx) + "," + Fmt3$(vy) + "," + Fmt3$(vz) + "," + PowerName$ + "," + FmtInt$(g_error) + "," + StopName$(g_stopReason)
    Print #202, a$, b$, g_eol$,
Fend
