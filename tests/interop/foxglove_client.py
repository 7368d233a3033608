"""A Foxglove WebSocket client with the `websockets` package: connects to the viewer asking for
SUBPROTOCOL (default foxglove.sdk.v1, the Foxglove SDK's name for the ws-protocol v1; or the
former name foxglove.websocket.v1, as Lichtblick and the ws-protocol libraries ask), checks the
advertised channels and their schemas, subscribes to some and decodes the messages that arrive.

Then it counts the poses that arrive over 3 s and fails if they come slower than MIN_HZ (the
viewer keeping up with the robot's rate while other clients are served).

usage: foxglove_client.py PORT [SUBPROTOCOL [MIN_HZ]]
"""

import asyncio
import json
import struct
import sys
import time

import websockets

WANTED = ["/robot/pose", "/reference/pose", "/telemetry", "/cmd", "/latency", "/ranges", "/ranges/echoes"]


async def main(port: int, subprotocol: str, min_hz: float) -> int:
    uri = f"ws://127.0.0.1:{port}"
    async with websockets.connect(uri, subprotocols=[subprotocol], max_size=None) as ws:
        if ws.subprotocol != subprotocol:
            print(f"subprotocol {ws.subprotocol!r}")
            return 1
        channels = {}
        info = None
        while len(channels) < 10 or info is None:
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if msg["op"] == "serverInfo":
                info = msg
            elif msg["op"] == "advertise":
                for ch in msg["channels"]:
                    channels[ch["topic"]] = ch
        for topic, ch in channels.items():
            if ch["encoding"] != "json" or ch.get("schemaEncoding") != "jsonschema" or not ch["schemaName"]:
                print(f"{topic}: {ch}")
                return 1
            json.loads(ch["schema"])
        if channels["/robot/pose"]["schemaName"] != "foxglove.PoseInFrame":
            print("the pose is not a foxglove.PoseInFrame")
            return 1
        subs = [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(WANTED)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        got = {t: 0 for t in WANTED}
        while min(got.values()) < 5:
            data = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(data, str):
                continue
            op, sub, _t = struct.unpack_from("<BIQ", data)
            if op != 1:
                continue
            topic = WANTED[sub]
            body = json.loads(data[13:])
            if topic.endswith("pose"):
                p = body["pose"]["position"]
                assert body["frame_id"] == "world" and all(k in p for k in "xyz"), body
                # stamps on the Unix clock (Foxglove shows them as dates), within a minute of now
                stamp = body["timestamp"]["sec"] + body["timestamp"]["nsec"] * 1e-9
                assert abs(stamp - time.time()) < 60, f"{topic} stamped {stamp}, now is {time.time()}"
            if topic == "/telemetry":
                assert len(body["theta_hat"]) == 6, body
            if topic == "/latency":
                assert body["round_trip_us"] > 0, body
            if topic == "/ranges/echoes":
                assert body["frame_id"] == "world" and isinstance(body["poses"], list), body
            if topic == "/ranges":
                assert len(body["range_m"]) == 32 and "stall_bumpers" in body, body
            got[topic] += 1
        poses, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < 3.0:
            data = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(data, bytes) and data[0] == 1 and struct.unpack_from("<I", data, 1)[0] == 0:
                poses += 1
        hz = poses / (time.monotonic() - t0)
        if hz < min_hz:
            print(f"{hz:.1f} poses/s where the robot sends at least {min_hz}")
            return 1
        print(f"foxglove client ({subprotocol}): ok, {len(channels)} channels, received {got}, {hz:.1f} poses/s")
        return 0


if __name__ == "__main__":
    sub = sys.argv[2] if len(sys.argv) > 2 else "foxglove.sdk.v1"
    sys.exit(asyncio.run(main(int(sys.argv[1]), sub, float(sys.argv[3]) if len(sys.argv) > 3 else 0.0)))
