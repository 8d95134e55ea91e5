' Watchdog.prg - the velocity watchdog (task 4): streaming stops when no VEL came within the WATCHDOG timeout.
' A task of its own, so that it fires even while the comm task is blocked in a send (spec sec. 3 "Watchdog").
#include "imuarm.inc"

Function WatchdogTask
    Do
        If g_state = ST_STREAMING Then
            ' Tmr is "a real number" (ref. Tmr): a timer reset by every VEL stays small, so its resolution is
            ' the 1 ms of Tmr even if it is a Real of 6 digits (the clock after 3 h would not be)
            If Tmr(WD_TIMER) > g_wdTimeout Then
                ' stop at the SPEED deceleration; not an error: a new VEL streams again
                Call RequestStop(SR_WATCHDOG)
            EndIf
        EndIf
        Wait 0.01
    Loop
Fend
