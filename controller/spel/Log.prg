' Log.prg - the motion log (task 5): controller time and joint angles at 100 Hz, and LOG / LOGGET.
' EPSON RC+ 5.0 allows 10,000 elements per global array (SPEL+ ref. B-2), so the log is a ring of LOG_CAP
' entries: LOGGET must fetch an entry within LOG_CAP / 100 s of its recording (README.md: motion log).
#include "imuarm.inc"

Global Double g_logT(9999)
Global Real g_logJ1(9999), g_logJ2(9999), g_logJ3(9999)
Global Real g_logJ4(9999), g_logJ5(9999), g_logJ6(9999)
' entries recorded since LOG,START (the protocol's indices run 0 .. g_logN - 1), and whether recording
Global Long g_logN
Global Long g_logOn

Function InitLog
    g_logOn = 0
    g_logN = 0
Fend

' One entry per Wait 0.01: about 100 Hz; each entry carries its own time, so a late one is seen as late.
Function LoggerTask
    Long k
    Do
        If g_logOn <> 0 And g_logN < LOG_MAX Then
            k = g_logN Mod LOG_CAP
            g_logT(k) = Tmr(CLOCK)
            g_logJ1(k) = Agl(1)
            g_logJ2(k) = Agl(2)
            g_logJ3(k) = Agl(3)
            g_logJ4(k) = Agl(4)
            g_logJ5(k) = Agl(5)
            g_logJ6(k) = Agl(6)
            g_logN = g_logN + 1
        EndIf
        Wait 0.01
    Loop
Fend

' LOG,START|STOP: START clears the log and records; STOP ends recording.
Function CmdLog
    Long code
    code = WordArg(0, "START", "STOP")
    If code <> 0 Then
        Call ReplyErr(code, g_errText$)
        Exit Function
    EndIf
    g_logOn = 0
    If g_arg$(0) = "START" Then
        g_logN = 0
        g_logOn = 1
    EndIf
    Call ReplyOk("")
Fend

' LOGGET,<first index>,<count <= 12>: <n total>,<count>, then count x <t>,<j1>,...,<j6>; count is 0 past
' the end. Entries already overwritten in the ring are refused rather than answered wrongly.
Function CmdLogGet
    Long code, first, cnt, n, k
    code = NumArg(0, 0, 999999)
    If code = 0 Then
        code = NumArg(1, 0, 12)
    EndIf
    If code = 0 Then
        If FloorL(g_num(0)) <> g_num(0) Or FloorL(g_num(1)) <> g_num(1) Then
            g_errText$ = "first and count must be whole numbers"
            code = E_BAD_FIELD
        EndIf
    EndIf
    n = g_logN
    first = FloorL(g_num(0))
    cnt = FloorL(g_num(1))
    If code = 0 And first < n - LOG_CAP Then
        g_errText$ = "entries before " + FmtInt$(n - LOG_CAP) + " are overwritten (the RC180 keeps " + FmtInt$(LOG_CAP) + ")"
        code = E_BAD_FIELD
    EndIf
    If code <> 0 Then
        Call ReplyErr(code, g_errText$)
        Exit Function
    EndIf
    If first + cnt > n Then
        cnt = n - first
    EndIf
    If cnt < 0 Then
        cnt = 0
    EndIf
    Print #201, g_seq$, ",OK,", FmtInt$(n), ",", FmtInt$(cnt),
    For k = first To first + cnt - 1
        Print #201, LogEntry$(k Mod LOG_CAP),
    Next k
    Print #201, g_eol$,
Fend

' ",t,j1,...,j6" of ring slot k.
Function LogEntry$(k As Long) As String
    LogEntry$ = "," + Fmt3$(g_logT(k)) + "," + Fmt3$(g_logJ1(k)) + "," + Fmt3$(g_logJ2(k)) + "," + Fmt3$(g_logJ3(k)) + "," + Fmt3$(g_logJ4(k)) + "," + Fmt3$(g_logJ5(k)) + "," + Fmt3$(g_logJ6(k))
Fend
