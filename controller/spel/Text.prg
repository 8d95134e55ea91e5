' Text.prg - numbers and names as the protocol writes and reads them (docs/controller-protocol.md sec. 1).
' Str$ may answer with an exponent ("1.000000E+014", SPEL+ ref. Str$) and Val of garbage is 0, so the program
' formats and checks numbers itself.
#include "imuarm.inc"

' An integer, no sign unless negative.
Function FmtInt$(n As Long) As String
    FmtInt$ = LTrim$(Str$(n))
Fend

' A real with at most 3 decimals (trailing zeros dropped), never an exponent.
Function Fmt3$(x As Double) As String
    Double a
    Long ip, fp
    String s$, f$
    a = Abs(x)
    ip = FloorL(a)
    fp = FloorL((a - ip) * 1000 + 0.5)
    If fp >= 1000 Then
        ip = ip + 1
        fp = fp - 1000
    EndIf
    s$ = FmtInt$(ip)
    If fp > 0 Then
        ' 1000 + fp has four digits: its last three are fp with leading zeros
        f$ = Right$(FmtInt$(1000 + fp), 3)
        Do While Right$(f$, 1) = "0"
            f$ = Left$(f$, Len(f$) - 1)
        Loop
        s$ = s$ + "." + f$
    EndIf
    If x < 0 And (ip > 0 Or fp > 0) Then
        s$ = "-" + s$
    EndIf
    Fmt3$ = s$
Fend

' The largest Long not above x, for |x| < 3.2e8. SPEL+ Int answers an Integer, -32768..32767 (ref. Int, Integer):
' the controller clock passes 32768 s after 9 h and a LOGGET index passes it after 5.5 min, so x is split into
' ten-thousands and a remainder, each of which an Integer holds.
Function FloorL(x As Double) As Long
    Long hi
    Double rest
    hi = Int(x / 10000) ' int16: |x| < 3.2e8 (clock under 10 years; indices, mm, deg far below), so |x / 10000| < 32768
    rest = x - hi * 10000.0
    FloorL = hi * 10000 + Int(rest) ' int16: 0 <= rest < 10000 by the line above
Fend

' True if s$ is one ASCII digit.
Function IsDigit(s$ As String) As Boolean
    Long c
    c = Asc(s$)
    IsDigit = (c >= 48 And c <= 57)
Fend

' True if s$ is a number of the protocol: -?(\d+(\.\d{1,6})?|\.\d{1,6}), no sign '+', no exponent.
Function IsNumber(s$ As String) As Boolean
    Long intDigits, fracDigits, seenDot, bad
    String c$
    intDigits = 0
    fracDigits = 0
    seenDot = 0
    bad = 0
    If Left$(s$, 1) = "-" Then
        s$ = Right$(s$, Len(s$) - 1)
    EndIf
    Do While Len(s$) > 0 And bad = 0
        c$ = Left$(s$, 1)
        s$ = Right$(s$, Len(s$) - 1)
        If c$ = "." Then
            If seenDot <> 0 Then
                bad = 1
            EndIf
            seenDot = 1
        ElseIf IsDigit(c$) Then
            If seenDot <> 0 Then
                fracDigits = fracDigits + 1
            Else
                intDigits = intDigits + 1
            EndIf
        Else
            bad = 1
        EndIf
    Loop
    If bad <> 0 Then
        IsNumber = False
    ElseIf seenDot <> 0 Then
        IsNumber = (fracDigits >= 1 And fracDigits <= 6)
    Else
        IsNumber = (intDigits >= 1)
    EndIf
Fend

' The value of a string IsNumber accepted. Val gets a leading 0 and always a decimal point, so that it
' answers a floating-point value (SPEL+ ref. Val: without a point the result is an integer) for any length.
Function NumValue(s$ As String) As Double
    Double sign
    sign = 1
    If Left$(s$, 1) = "-" Then
        sign = -1
        s$ = Right$(s$, Len(s$) - 1)
    EndIf
    If Left$(s$, 1) = "." Then
        s$ = "0" + s$
    EndIf
    If Not HasDot(s$) Then
        s$ = s$ + ".0"
    EndIf
    NumValue = sign * Val(s$)
Fend

Function HasDot(s$ As String) As Boolean
    Long found
    found = 0
    Do While Len(s$) > 0 And found = 0
        If Left$(s$, 1) = "." Then
            found = 1
        EndIf
        s$ = Right$(s$, Len(s$) - 1)
    Loop
    HasDot = (found <> 0)
Fend

Function StateName$(s As Long) As String
    If s = ST_OFF Then
        StateName$ = "OFF"
    ElseIf s = ST_IDLE Then
        StateName$ = "IDLE"
    ElseIf s = ST_MOVING Then
        StateName$ = "MOVING"
    ElseIf s = ST_STREAMING Then
        StateName$ = "STREAMING"
    ElseIf s = ST_STOPPING Then
        StateName$ = "STOPPING"
    Else
        StateName$ = "ERROR"
    EndIf
Fend

Function StopName$(r As Long) As String
    If r = SR_NONE Then
        StopName$ = "NONE"
    ElseIf r = SR_CMD Then
        StopName$ = "CMD"
    ElseIf r = SR_WATCHDOG Then
        StopName$ = "WATCHDOG"
    ElseIf r = SR_LINK Then
        StopName$ = "LINK"
    ElseIf r = SR_LIMIT Then
        StopName$ = "LIMIT"
    ElseIf r = SR_WORKSPACE Then
        StopName$ = "WORKSPACE"
    ElseIf r = SR_SINGULARITY Then
        StopName$ = "SINGULARITY"
    Else
        StopName$ = "ERROR"
    EndIf
Fend

Function PowerName$ As String
    If g_powerHigh <> 0 Then
        PowerName$ = "HIGH"
    Else
        PowerName$ = "LOW"
    EndIf
Fend
