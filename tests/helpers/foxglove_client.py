"""A client of the Foxglove WebSocket protocol (the ``foxglove.sdk.v1`` subprotocol, as the
Foxglove app speaks it): read the server's advertisements, subscribe to topics by name, and
collect their messages (JSON-encoded channels decoded) with the time each arrived."""

from __future__ import annotations

import asyncio
import json
import struct
import time

MESSAGE_DATA = 0x01  # binary opcode: u8 op, u32 subscription id, u64 log time [ns], payload


async def _collect(url: str, topics: list[str], seconds: float, connect_timeout: float):
    import websockets

    deadline = time.monotonic() + connect_timeout
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=5)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.5)
    got: dict[str, list] = {t: [] for t in topics}
    channels, subscribed = {}, {}
    info = None
    async with ws:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                m = await asyncio.wait_for(ws.recv(), timeout=max(0.01, end - time.monotonic()))
            except (TimeoutError, websockets.exceptions.ConnectionClosed):
                break  # the time is up, or the server ended (the run is over)
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "serverInfo":
                    info = d
                elif d["op"] == "advertise":
                    new = []
                    for c in d["channels"]:
                        channels[c["id"]] = c
                        if c["topic"] in got and c["id"] not in subscribed.values():
                            sub_id = len(subscribed) + 1
                            subscribed[c["topic"]] = c["id"]
                            new.append({"id": sub_id, "channelId": c["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            op, sub_id, log_time = struct.unpack_from("<BIQ", m)
            if op != MESSAGE_DATA:
                continue
            topic = list(subscribed)[sub_id - 1]
            payload = m[13:]
            if channels[subscribed[topic]]["encoding"] == "json":
                payload = json.loads(payload)
            got[topic].append((time.monotonic(), log_time, payload))
    return (
        info,
        {subscribed_topic: channels[cid] for subscribed_topic, cid in subscribed.items()},
        got,
    )


def collect(url: str, topics: list[str], seconds: float, connect_timeout: float = 60.0):
    """(serverInfo, {topic: channel advertisement}, {topic: [(arrival [s], log time [ns],
    message)]}) after listening ``seconds``."""
    return asyncio.run(_collect(url, topics, seconds, connect_timeout))
