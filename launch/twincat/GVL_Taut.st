(* GVL_Taut: the PLC variables taut reads and writes over ADS. Their names are the
   defaults of taut's symbol map (launch/twincat/symbols.toml).

   NOT COMPILED. Written for TwinCAT 3.1 (Structured Text), but this repository has
   no TwinCAT: it has never been compiled, downloaded or run on a PLC. taut's ADS
   backend has only ever talked to the project's own fake ADS server.

   The arrays have 6 elements, the cables of the lab robot (lab-6c3d.toml). For
   another robot change every 6 here and nCables in FB_TautDrives together; taut
   refuses to start when the sizes differ from its robot file. *)
{attribute 'qualified_only'}
VAR_GLOBAL
    (* Written by taut every tick, in one ADS sum-write. *)
    setpoint_n     : ARRAY [1..6] OF LREAL;  (* tension setpoint per cable, N *)
    heartbeat      : UDINT;                  (* +1 every taut tick: watched below *)
    enable         : BOOL;                   (* TRUE only while taut is armed *)
    tick           : ULINT;                  (* taut's control tick of these setpoints;
                                                optional in the map, only stored here *)

    (* Read by taut every tick, in one ADS sum-read. *)
    tension_n      : ARRAY [1..6] OF LREAL;  (* measured tension per cable, N *)
    tension_counts : ARRAY [1..6] OF INT;    (* the same as raw EL3064 counts, for a
                                                map with tension_unit = "el3064_counts" *)
    cable_length_m : ARRAY [1..6] OF LREAL;  (* cable length per cable, m *)
    status         : UDINT;                  (* bit 0 enabled, bit 1 watchdog tripped,
                                                bit 2 drive error *)
    plc_heartbeat  : UDINT;                  (* +1 every PLC cycle *)
END_VAR
