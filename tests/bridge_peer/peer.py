#!/usr/bin/env python3
"""Independent peers for the bridge tests, written from the documented formats only
(src/bridge/datagram.rs layout, the tag map of scenes/bridge/tagmap.toml), not from the Rust code.

  peer.py udp PORT N RATE_HZ      send N datagrams to 127.0.0.1:PORT at RATE_HZ
  peer.py opcua PORT N RATE_HZ    serve OPC UA (python asyncua) on 127.0.0.1:PORT; prints READY,
                                  waits for a line on stdin, then publishes N frames at RATE_HZ

Frame k (both peers): t_s = 0.5 + k / rate, channel i = round(sin(k/7 + i), 6) * (i + 1),
mode = k % 4, alarms = k % 3.
"""
import math
import socket
import struct
import sys
import time
import zlib

CHANNELS = ["heave_cmd_m", "mru_heave_m", "mru_vel_mps", "gt001_stroke_m", "pt001_air_bar",
            "pt002_fluid_bar", "wt001_rack_N", "wt002_hook_N", "wt003_wob_N", "drive_speed_rpm",
            "drive_torque_sp_Nm"]


def frame(k, rate):
    t = 0.5 + k / rate
    vals = [round(math.sin(k / 7.0 + i), 6) * (i + 1) for i in range(11)]
    return t, vals, k % 4, k % 3


def udp(port, n, rate):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    session = 0x5EED0001
    t0 = time.monotonic()
    for k in range(n):
        due = t0 + k / rate
        now = time.monotonic()
        if due > now:
            time.sleep(due - now)
        t, vals, mode, alarms = frame(k, rate)
        body = struct.pack("<4sBBBBIIQdq11d", b"CTWN", 1, mode, 11, 0, session, alarms, k, t,
                           time.time_ns(), *vals)
        assert len(body) == 128
        s.sendto(body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF), ("127.0.0.1", port))


async def opcua(port, n, rate):
    import asyncio
    from asyncua import Server, ua

    server = Server()
    await server.init()
    server.set_endpoint(f"opc.tcp://127.0.0.1:{port}/")
    server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
    idx = await server.register_namespace("urn:independent:rig")
    assert idx == 2, idx
    rig = await server.nodes.objects.add_folder(ua.NodeId("Rig", idx), "Rig")
    nodes = {}
    for name in ["t_s"] + CHANNELS:
        nodes[name] = await rig.add_variable(ua.NodeId(f"Rig.{name}", idx), name, 0.0,
                                             varianttype=ua.VariantType.Double)
    nodes["mode"] = await rig.add_variable(ua.NodeId("Rig.mode", idx), "mode", 0,
                                           varianttype=ua.VariantType.Byte)
    nodes["alarms"] = await rig.add_variable(ua.NodeId("Rig.alarms", idx), "alarms", 0,
                                             varianttype=ua.VariantType.UInt32)
    async with server:
        print("READY", flush=True)
        await asyncio.get_running_loop().run_in_executor(None, sys.stdin.readline)
        t0 = time.monotonic()
        for k in range(n):
            due = t0 + k / rate
            now = time.monotonic()
            if due > now:
                await asyncio.sleep(due - now)
            t, vals, mode, alarms = frame(k, rate)
            stamp = ua.DateTime.utcnow() if hasattr(ua.DateTime, "utcnow") else None
            import datetime
            stamp = datetime.datetime.now(datetime.timezone.utc)

            def dv(v, vt):
                return ua.DataValue(ua.Variant(v, vt), SourceTimestamp=stamp, ServerTimestamp=stamp)

            await nodes["t_s"].write_value(dv(t, ua.VariantType.Double))
            for name, v in zip(CHANNELS, vals):
                await nodes[name].write_value(dv(v, ua.VariantType.Double))
            await nodes["mode"].write_value(dv(mode, ua.VariantType.Byte))
            await nodes["alarms"].write_value(dv(alarms, ua.VariantType.UInt32))
        await asyncio.sleep(1.0)
        print("DONE", flush=True)


if __name__ == "__main__":
    kind, port, n, rate = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
    if kind == "udp":
        udp(port, n, rate)
    else:
        import asyncio
        asyncio.run(opcua(port, n, rate))
