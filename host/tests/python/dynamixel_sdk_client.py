"""ROBOTIS' official Python SDK (dynamixel-sdk 4.1.0) against `conductor sim serve`.

    dynamixel_sdk_client.py PORT BAUD

Runs ping, broadcast ping, read/write, group sync write/read and group bulk read on the
bundled robot's servos (IDs 1-10) and prints what it saw as one JSON object; any failure of the
SDK's own checks is reported in "errors". The Rust test decides what is right.
"""
import json
import sys
import time

from dynamixel_sdk import (COMM_SUCCESS, GroupBulkRead, GroupSyncRead, GroupSyncWrite,
                           PacketHandler, PortHandler)

TORQUE_ENABLE, GOAL_POSITION, PRESENT_POSITION, PRESENT_TEMPERATURE = 64, 116, 132, 146
PROFILE_VELOCITY, MAX_POSITION_LIMIT = 112, 48


def main(port_name, baud):
    out = {"errors": []}
    port = PortHandler(port_name)
    if not port.openPort() or not port.setBaudRate(int(baud)):
        out["errors"].append("cannot open the port")
        return out
    ph = PacketHandler(2.0)

    def check(what, result, error=0):
        if result != COMM_SUCCESS:
            out["errors"].append(f"{what}: {ph.getTxRxResult(result)}")
        elif error:
            out["errors"].append(f"{what}: {ph.getRxPacketError(error)}")

    model, result, error = ph.ping(port, 1)
    check("ping 1", result, error)
    out["ping_model"] = model
    _, result, _ = ph.ping(port, 77)
    out["ping_absent_result"] = ph.getTxRxResult(result)

    found, result = ph.broadcastPing(port)
    check("broadcast ping", result)
    out["broadcast_ids"] = sorted(found)

    # Read/write: EEPROM is writable with torque off and refused with torque on.
    result, error = ph.write4ByteTxRx(port, 4, MAX_POSITION_LIMIT, 4000)
    check("write max position limit", result, error)
    value, result, error = ph.read4ByteTxRx(port, 4, MAX_POSITION_LIMIT)
    check("read max position limit", result, error)
    out["max_position_limit"] = value
    result, error = ph.write1ByteTxRx(port, 4, TORQUE_ENABLE, 1)
    check("torque on", result, error)
    result, error = ph.write4ByteTxRx(port, 4, MAX_POSITION_LIMIT, 4095)
    out["eeprom_with_torque_on_error"] = ph.getRxPacketError(error) if error else ""
    result, error = ph.write1ByteTxRx(port, 4, TORQUE_ENABLE, 7)
    out["out_of_range_error"] = ph.getRxPacketError(error) if error else ""

    # Group sync write: the right elbow (ID 4) and head pan (ID 9) to new goals, slowly.
    start = {}
    for dxl in (4, 9):
        value, result, error = ph.read4ByteTxRx(port, dxl, PRESENT_POSITION)
        check(f"read present {dxl}", result, error)
        start[dxl] = value
        ph.write1ByteTxRx(port, dxl, TORQUE_ENABLE, 1)
        ph.write4ByteTxRx(port, dxl, PROFILE_VELOCITY, 100)
    goals = {4: start[4] + 300, 9: start[9] - 200}
    sync_write = GroupSyncWrite(port, ph, GOAL_POSITION, 4)
    for dxl, goal in goals.items():
        sync_write.addParam(dxl, list(int(goal).to_bytes(4, "little", signed=True)))
    check("group sync write", sync_write.txPacket())
    time.sleep(1.5)

    # Group sync read of the present positions.
    sync_read = GroupSyncRead(port, ph, PRESENT_POSITION, 4)
    for dxl in goals:
        sync_read.addParam(dxl)
    check("group sync read", sync_read.txRxPacket())
    out["goals"] = {str(k): v for k, v in goals.items()}
    out["sync_read"] = {}
    for dxl in goals:
        if sync_read.isAvailable(dxl, PRESENT_POSITION, 4):
            raw = sync_read.getData(dxl, PRESENT_POSITION, 4)
            out["sync_read"][str(dxl)] = raw - (1 << 32) if raw >= 1 << 31 else raw

    # Group bulk read: different registers of different servos in one packet.
    bulk = GroupBulkRead(port, ph)
    bulk.addParam(4, PRESENT_POSITION, 4)
    bulk.addParam(9, PRESENT_TEMPERATURE, 1)
    bulk.addParam(1, MAX_POSITION_LIMIT, 4)
    check("group bulk read", bulk.txRxPacket())
    out["bulk_read"] = {
        "4_position": bulk.getData(4, PRESENT_POSITION, 4)
        if bulk.isAvailable(4, PRESENT_POSITION, 4) else None,
        "9_temperature": bulk.getData(9, PRESENT_TEMPERATURE, 1)
        if bulk.isAvailable(9, PRESENT_TEMPERATURE, 1) else None,
        "1_max_limit": bulk.getData(1, MAX_POSITION_LIMIT, 4)
        if bulk.isAvailable(1, MAX_POSITION_LIMIT, 4) else None,
    }
    for dxl in (4, 9):
        ph.write1ByteTxRx(port, dxl, TORQUE_ENABLE, 0)
    port.closePort()
    return out


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:3])))
