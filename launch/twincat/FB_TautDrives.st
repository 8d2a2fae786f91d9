(* FB_TautDrives: the PLC side of taut's ADS drive link, for six AX5201 axes in
   torque mode (SoE) and six load cells on EL3064 inputs. Call it every cycle of a
   1 ms task (see MAIN.st).

   NOT COMPILED. Written for TwinCAT 3.1 (Structured Text), but this repository has
   no TwinCAT: it has never been compiled, downloaded or run on a PLC. The SoE bits
   below (master control word S-0-0134, drive status word S-0-0135) follow the
   SERCOS drive profile; check them against your AX5000 documentation and your I/O
   mapping before the first power-on.

   What it does, every cycle:
   1. watches taut's heartbeat: frozen longer than tWatchdog -> the drives go off
      and the trip latches. taut cannot be trusted to be alive; this watchdog is the
      safety, not taut. The trip clears only once the heartbeat runs again while
      taut holds enable FALSE (taut does so before every arm);
   2. enables the axes only with taut's enable, no trip and no drive error;
   3. maps each tension setpoint to a torque command: torque = tension x drum radius,
      in 0.1 % of the motor's rated torque (S-0-0080); disabled -> 0 and drive off
      (the motor brake holds the drum);
   4. scales the EL3064 counts (0..32767 = 0..10 V) to newtons with a per-cable
      calibration, and offers both the newtons and the raw counts to taut;
   5. reports the cable lengths, the status word and its own heartbeat. *)
FUNCTION_BLOCK FB_TautDrives
VAR_INPUT
    tWatchdog      : TIME := T#20MS;        (* taut's heartbeat must change within this *)
END_VAR
VAR CONSTANT
    nCables        : INT := 6;              (* = the arrays of GVL_Taut *)
END_VAR
VAR
    (* Process data, linked in the I/O tree. *)
    nDriveStatus   AT %I* : ARRAY [1..6] OF UINT;  (* AT S-0-0135, drive status word *)
    nPositionInc   AT %I* : ARRAY [1..6] OF DINT;  (* AT S-0-0051, position feedback *)
    nLoadCell      AT %I* : ARRAY [1..6] OF INT;   (* EL3064 channel value *)
    nDriveControl  AT %Q* : ARRAY [1..6] OF UINT;  (* MDT S-0-0134, master control word *)
    nTorqueCmd     AT %Q* : ARRAY [1..6] OF INT;   (* MDT S-0-0080, torque command *)

    (* Mechanics and calibration per cable: set them for your robot. *)
    fDrumRadiusM   : ARRAY [1..6] OF LREAL := [6(0.02)];   (* m *)
    fRatedTorqueNm : ARRAY [1..6] OF LREAL := [6(1.0)];    (* motor rated torque, N*m *)
    fSign          : ARRAY [1..6] OF LREAL := [6(1.0)];    (* +1 or -1: winding direction *)
    fMetresPerInc  : ARRAY [1..6] OF LREAL := [6(1.0E-6)]; (* cable per position increment *)
    fLength0M      : ARRAY [1..6] OF LREAL := [6(1.0)];    (* cable length at position 0, m *)
    fNPerVolt      : ARRAY [1..6] OF LREAL := [6(20.0)];   (* load cell gain, N/V *)
    fOffsetN       : ARRAY [1..6] OF LREAL := [6(0.0)];    (* load cell offset, N *)
    fMaxTensionN   : LREAL := 150.0;        (* never command more, whatever taut sends *)

    (* State. *)
    nLastHeartbeat : UDINT;
    tonWatchdog    : TON;
    bTripped       : BOOL := TRUE;          (* off until taut shows a live heartbeat *)
    bAlive         : BOOL;
    bDriveError    : BOOL;
    bEnabled       : BOOL;
    i              : INT;
    fTension       : LREAL;
END_VAR

GVL_Taut.plc_heartbeat := GVL_Taut.plc_heartbeat + 1;

(* 1. taut's heartbeat. *)
bAlive := GVL_Taut.heartbeat <> nLastHeartbeat;
nLastHeartbeat := GVL_Taut.heartbeat;
tonWatchdog(IN := NOT bAlive, PT := tWatchdog);
IF tonWatchdog.Q THEN
    bTripped := TRUE;
ELSIF bAlive AND NOT GVL_Taut.enable THEN
    bTripped := FALSE;
END_IF

(* 2. Enable. S-0-0135 bit 13: drive error (C1D). *)
bDriveError := FALSE;
FOR i := 1 TO nCables DO
    bDriveError := bDriveError OR ((nDriveStatus[i] AND 16#2000) <> 0);
END_FOR
bEnabled := GVL_Taut.enable AND NOT bTripped AND NOT bDriveError;

FOR i := 1 TO nCables DO
    (* 3. Tension setpoint -> torque command. S-0-0134 bits 15, 14, 13: drive on,
       drive enable, no halt; bits 9, 8 = 0: the primary operating mode (set the
       drive's S-0-0032 to torque control in its startup list). *)
    IF bEnabled THEN
        fTension := LIMIT(0.0, GVL_Taut.setpoint_n[i], fMaxTensionN);
        nTorqueCmd[i] := LREAL_TO_INT(fSign[i] * fTension * fDrumRadiusM[i]
                                      / fRatedTorqueNm[i] * 1000.0);
        nDriveControl[i] := 16#E000;
    ELSE
        nTorqueCmd[i] := 0;
        nDriveControl[i] := 16#0000;
    END_IF

    (* 4. Load cells: 10 V = 32767 counts. *)
    GVL_Taut.tension_counts[i] := nLoadCell[i];
    GVL_Taut.tension_n[i] := INT_TO_LREAL(nLoadCell[i]) * 10.0 / 32767.0 * fNPerVolt[i]
                             + fOffsetN[i];

    (* 5. Cable length from the drive's position. *)
    GVL_Taut.cable_length_m[i] := fLength0M[i] + DINT_TO_LREAL(nPositionInc[i]) * fMetresPerInc[i];
END_FOR

(* 5. Status word, as taut decodes it (PlcStatus). *)
GVL_Taut.status := 0;
IF bEnabled THEN GVL_Taut.status := GVL_Taut.status OR 1; END_IF
IF bTripped THEN GVL_Taut.status := GVL_Taut.status OR 2; END_IF
IF bDriveError THEN GVL_Taut.status := GVL_Taut.status OR 4; END_IF
