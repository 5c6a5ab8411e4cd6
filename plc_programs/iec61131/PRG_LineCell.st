(* Example line programme: measure each part with a stationary measurement, then check the result.

   The CASE on fbGateway.Transfer is THE place to plug in the vendor's Modbus TCP client block:
   each branch names the function code, start address and count to use. Connect the client to
   the gateway (port 502 in production, 5020 in the demo; unit id plc.unit_id) and map its
   done/error outputs to xMbDone/xMbError. *)
PROGRAM PRG_LineCell
VAR
    fbGateway : FB_GatewayAction;
    aInputs : ARRAY[0..77] OF WORD;
    aArgs : ARRAY[0..9] OF WORD;
    xPartPresent : BOOL;            (* from the line: a part waits at the cell *)
    xStartMeasurement : BOOL;
    nState : INT;
    rPartX : REAL;
    rPartY : REAL;
    rPartZ : REAL;
    xPartOk : BOOL;
    (* Modbus client wiring (vendor block) *)
    xMbExecute : BOOL;
    nMbFunction : USINT;            (* 4 read input registers, 16 write registers, 6 write register, 5 write coil *)
    nMbAddress : UINT;              (* 0-based protocol address *)
    nMbCount : UINT;
    wMbSingleValue : WORD;          (* FC 6 / FC 5 value *)
    xMbDone : BOOL;
    xMbError : BOOL;
    (* gateway heartbeat supervision *)
    wLastHeartbeat : WORD;
    tonHeartbeat : TON;
    xGatewayAlive : BOOL;
END_VAR

    CASE nState OF
    0: (* wait for a part *)
        xStartMeasurement := FALSE;
        IF xPartPresent THEN
            nState := 10;
        END_IF

    10: (* measure it *)
        xStartMeasurement := TRUE;
        IF fbGateway.Done THEN
            rPartX := fbGateway.MeasX;
            rPartY := fbGateway.MeasY;
            rPartZ := fbGateway.MeasZ;
            xPartOk := fbGateway.MeasValid;
            nState := 20;
        ELSIF fbGateway.Error THEN
            (* fbGateway.ErrorID: see docs/register-map.md; ERR_FAULT_LATCHED needs ACTION_FAULT_RESET *)
            xPartOk := FALSE;
            nState := 20;
        END_IF

    20: (* release the part *)
        xStartMeasurement := FALSE;
        IF NOT xPartPresent THEN
            nState := 0;
        END_IF
    END_CASE

    fbGateway(
        Execute := xStartMeasurement,
        ActionNumber := ACTION_STATIONARY_MEASUREMENT,
        StationaryMode := 1,
        TransferDone := xMbDone,
        TransferError := xMbError,
        aInputs := aInputs,
        aArgs := aArgs);

    (* ---- plug the vendor Modbus client in here -------------------------------------------- *)
    xMbExecute := fbGateway.Transfer <> XFER_NONE;
    CASE fbGateway.Transfer OF
    XFER_READ_INPUTS:
        nMbFunction := 4;
        nMbAddress := ADR_Heartbeat;
        nMbCount := INPUT_COUNT;    (* data -> aInputs *)
    XFER_WRITE_ARGS:
        nMbFunction := 16;
        nMbAddress := ADR_GoToHz;
        nMbCount := ARG_COUNT;      (* data <- aArgs *)
    XFER_WRITE_ACTION:
        nMbFunction := 6;
        nMbAddress := ADR_PlcAction;
        nMbCount := 1;
        wMbSingleValue := UINT_TO_WORD(ACTION_STATIONARY_MEASUREMENT);
    XFER_REQUEST_ON:
        nMbFunction := 5;
        nMbAddress := ADR_PlcActionRequest;
        nMbCount := 1;
        wMbSingleValue := 16#FF00;  (* coil ON *)
    XFER_REQUEST_OFF:
        nMbFunction := 5;
        nMbAddress := ADR_PlcActionRequest;
        nMbCount := 1;
        wMbSingleValue := 16#0000;  (* coil OFF *)
    END_CASE
    (* fbVendorClient(REQ := xMbExecute, MB_MODE := ..., MB_DATA_ADDR := nMbAddress, MB_DATA_LEN := nMbCount,
                      MB_DATA_PTR := ..., DONE => xMbDone, ERROR => xMbError);
       Give each transfer a fresh rising edge of REQ if the vendor block needs one. *)
    (* ------------------------------------------------------------------------------------------ *)

    (* the gateway increments Heartbeat every 0.5 s; no change for 2 s means it is gone *)
    tonHeartbeat(IN := aInputs[ADR_Heartbeat] = wLastHeartbeat, PT := T#2S);
    IF aInputs[ADR_Heartbeat] <> wLastHeartbeat THEN
        wLastHeartbeat := aInputs[ADR_Heartbeat];
    END_IF
    xGatewayAlive := NOT tonHeartbeat.Q;
END_PROGRAM
