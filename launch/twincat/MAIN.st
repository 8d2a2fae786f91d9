(* MAIN: runs FB_TautDrives in a 1 ms PLC task.
   NOT COMPILED: this repository has no TwinCAT (see FB_TautDrives.st). *)
PROGRAM MAIN
VAR
    fbTaut : FB_TautDrives;
END_VAR

fbTaut(tWatchdog := T#20MS);
