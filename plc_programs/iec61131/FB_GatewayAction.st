(* PLC side of the gateway's PlcAction handshake (docs/plc-interface.md).

   PLCopen-style block: a rising edge of Execute runs gateway action ActionNumber; Busy, Done and Error
   are exclusive; Done/Error/ErrorID stay until the next Execute edge.

   The block does not talk Modbus itself. It says which transfer it needs in Transfer (XFER_*
   in GVL_Gateway) and waits for TransferDone or TransferError. The calling program maps each
   transfer onto the vendor's Modbus client block (Siemens MB_CLIENT, Beckhoff Tc2_ModbusSrv
   FB_MBReadInputRegs / FB_MBWriteRegs / FB_MBWriteSingleCoil, CODESYS ModbusTCP client, ...),
   using the process images aInputs (input registers 0..INPUT_COUNT-1, read with FC 4) and
   aArgs (holding registers ADR_GoToHz.., written with FC 16). See PRG_LineCell for the place
   to plug the vendor block in.

   Word order: the gateway's plc.word_order setting (ABCD by default: high word first). *)
FUNCTION F_WordsToReal : REAL
VAR_INPUT
    wHigh : WORD;
    wLow : WORD;
END_VAR
VAR
    dwBits : DWORD;
    pReal : POINTER TO REAL;
END_VAR
    dwBits := SHL(WORD_TO_DWORD(wHigh), 16) OR WORD_TO_DWORD(wLow);
    pReal := ADR(dwBits);
    F_WordsToReal := pReal^;
END_FUNCTION

FUNCTION F_RealToDword : DWORD
VAR_INPUT
    rValue : REAL;
END_VAR
VAR
    pBits : POINTER TO DWORD;
END_VAR
    pBits := ADR(rValue);
    F_RealToDword := pBits^;
END_FUNCTION

FUNCTION_BLOCK FB_GatewayAction
VAR_INPUT
    Execute : BOOL;             (* rising edge: run Action *)
    ActionNumber : UINT;        (* ACTION_* *)
    GoToHz : REAL;              (* rad, action 1 *)
    GoToV : REAL;               (* rad, action 1 *)
    GoToDistance : REAL;        (* m, action 1 *)
    GoToFindTarget : BOOL;      (* action 1 *)
    StationaryMode : UINT;      (* 0 standard, 1 fast, 2 precise; action 2 *)
    TargetId : UINT;            (* action 3 *)
    PlanNumber : UINT;          (* action 11 *)
    Timeout : TIME := T#120S;   (* whole handshake, including waiting for RobotReady *)
    TransferDone : BOOL;        (* from the vendor Modbus block: the requested transfer finished *)
    TransferError : BOOL;       (* from the vendor Modbus block: the requested transfer failed *)
END_VAR
VAR_OUTPUT
    Busy : BOOL;
    Done : BOOL;
    Error : BOOL;
    ErrorID : UINT;             (* the gateway's ERR_*, or ERR_PLC_* below for PLC-side failures *)
    CellStatus : UINT;          (* CELL_*: why the gateway is not ready *)
    Transfer : INT;             (* XFER_*: the Modbus transfer the caller must perform now *)
    MeasX : REAL;               (* mm, action 2 result *)
    MeasY : REAL;
    MeasZ : REAL;
    MeasQ0 : REAL;
    MeasQ1 : REAL;
    MeasQ2 : REAL;
    MeasQ3 : REAL;
    MeasValid : BOOL;
END_VAR
VAR_IN_OUT
    aInputs : ARRAY[0..77] OF WORD;  (* input registers 0..INPUT_COUNT-1, filled by XFER_READ_INPUTS *)
    aArgs : ARRAY[0..9] OF WORD;     (* holding registers ADR_GoToHz..ADR_PlanNumber for XFER_WRITE_ARGS *)
END_VAR
VAR CONSTANT
    ERR_PLC_TIMEOUT : UINT := 16#F001;      (* the handshake did not finish within Timeout *)
    ERR_PLC_TRANSFER : UINT := 16#F002;     (* the Modbus client reported an error *)
END_VAR
VAR
    nStep : INT;
    xExecuteOld : BOOL;
    wStatus : WORD;
    tonTimeout : TON;
    dwTmp : DWORD;
END_VAR

    tonTimeout(IN := Busy, PT := Timeout);

    IF Execute AND NOT xExecuteOld AND NOT Busy THEN
        Busy := TRUE;
        Done := FALSE;
        Error := FALSE;
        ErrorID := 0;
        nStep := 10;
    END_IF
    xExecuteOld := Execute;

    IF Busy AND TransferError THEN
        Transfer := XFER_NONE;
        nStep := 900;
        ErrorID := ERR_PLC_TRANSFER;
    ELSIF Busy AND tonTimeout.Q THEN
        Transfer := XFER_NONE;
        nStep := 900;
        ErrorID := ERR_PLC_TIMEOUT;
    END_IF

    CASE nStep OF
    0: (* idle *)
        Transfer := XFER_NONE;

    10: (* wait for RobotReady: read the status block *)
        Transfer := XFER_READ_INPUTS;
        IF TransferDone THEN
            Transfer := XFER_NONE;
            wStatus := aInputs[ADR_HandshakeStatus];
            CellStatus := WORD_TO_UINT(aInputs[ADR_CellStatus]);
            IF (SHR(wStatus, BIT_StatusRobotReady) AND 16#1) = 1 THEN
                nStep := 20;
            END_IF
        END_IF

    20: (* write the arguments (one FC 16) *)
        dwTmp := F_RealToDword(GoToHz);
        aArgs[ADR_GoToHz - ADR_GoToHz] := DWORD_TO_WORD(SHR(dwTmp, 16));
        aArgs[ADR_GoToHz - ADR_GoToHz + 1] := DWORD_TO_WORD(dwTmp);
        dwTmp := F_RealToDword(GoToV);
        aArgs[ADR_GoToV - ADR_GoToHz] := DWORD_TO_WORD(SHR(dwTmp, 16));
        aArgs[ADR_GoToV - ADR_GoToHz + 1] := DWORD_TO_WORD(dwTmp);
        dwTmp := F_RealToDword(GoToDistance);
        aArgs[ADR_GoToDistance - ADR_GoToHz] := DWORD_TO_WORD(SHR(dwTmp, 16));
        aArgs[ADR_GoToDistance - ADR_GoToHz + 1] := DWORD_TO_WORD(dwTmp);
        aArgs[ADR_GoToFindTarget - ADR_GoToHz] := BOOL_TO_WORD(GoToFindTarget);
        aArgs[ADR_StationaryMode - ADR_GoToHz] := UINT_TO_WORD(StationaryMode);
        aArgs[ADR_TargetId - ADR_GoToHz] := UINT_TO_WORD(TargetId);
        aArgs[ADR_PlanNumber - ADR_GoToHz] := UINT_TO_WORD(MAX(PlanNumber, 1));
        Transfer := XFER_WRITE_ARGS;
        IF TransferDone THEN
            Transfer := XFER_NONE;
            nStep := 30;
        END_IF

    30: (* write PlcAction (one FC 6; the caller takes the value from ActionNumber) *)
        Transfer := XFER_WRITE_ACTION;
        IF TransferDone THEN
            Transfer := XFER_NONE;
            nStep := 40;
        END_IF

    40: (* request pulse, rising half: the gateway latches here *)
        Transfer := XFER_REQUEST_ON;
        IF TransferDone THEN
            Transfer := XFER_NONE;
            nStep := 50;
        END_IF

    50: (* request pulse, falling half *)
        Transfer := XFER_REQUEST_OFF;
        IF TransferDone THEN
            Transfer := XFER_NONE;
            nStep := 60;
        END_IF

    60: (* wait for Done or Error of this request *)
        Transfer := XFER_READ_INPUTS;
        IF TransferDone THEN
            Transfer := XFER_NONE;
            wStatus := aInputs[ADR_HandshakeStatus];
            IF (SHR(wStatus, BIT_StatusBusy) AND 16#1) = 0 THEN
                IF (SHR(wStatus, BIT_StatusDone) AND 16#1) = 1 THEN
                    nStep := 100;
                ELSIF (SHR(wStatus, BIT_StatusError) AND 16#1) = 1 THEN
                    ErrorID := WORD_TO_UINT(aInputs[ADR_ErrorID]);
                    CellStatus := WORD_TO_UINT(aInputs[ADR_CellStatus]);
                    nStep := 900;
                END_IF
            END_IF
        END_IF

    100: (* Done: copy the results out of the status block just read *)
        MeasX := F_WordsToReal(aInputs[ADR_MeasX], aInputs[ADR_MeasX + 1]);
        MeasY := F_WordsToReal(aInputs[ADR_MeasY], aInputs[ADR_MeasY + 1]);
        MeasZ := F_WordsToReal(aInputs[ADR_MeasZ], aInputs[ADR_MeasZ + 1]);
        MeasQ0 := F_WordsToReal(aInputs[ADR_MeasQ0], aInputs[ADR_MeasQ0 + 1]);
        MeasQ1 := F_WordsToReal(aInputs[ADR_MeasQ1], aInputs[ADR_MeasQ1 + 1]);
        MeasQ2 := F_WordsToReal(aInputs[ADR_MeasQ2], aInputs[ADR_MeasQ2 + 1]);
        MeasQ3 := F_WordsToReal(aInputs[ADR_MeasQ3], aInputs[ADR_MeasQ3 + 1]);
        MeasValid := aInputs[ADR_MeasValid] = 1;
        Busy := FALSE;
        Done := TRUE;
        nStep := 0;

    900: (* Error *)
        Transfer := XFER_NONE;
        Busy := FALSE;
        Error := TRUE;
        nStep := 0;
    END_CASE
END_FUNCTION_BLOCK
