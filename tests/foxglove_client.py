"""A Foxglove WebSocket client for the live tests and the live benchmark: connect, subscribe
to topics, collect every message until the server closes (the ``websockets`` package; the
Foxglove WebSocket protocol's JSON control messages and binary message-data frames)."""

import asyncio
import base64
import json
import struct

import websockets

#: the SDK's protocol names (the same protocol as foxglove.websocket.v1, renamed)
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode of a message on a subscription


def protobuf_class(channel):
    """The message class of an advertised protobuf channel, from its FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def decoder(channel):
    """bytes -> message of an advertised channel (JSON dict or protobuf message)."""
    if channel["encoding"] == "json":
        return json.loads
    cls = protobuf_class(channel)
    return cls.FromString


async def _collect(url, topics, timeout, on_subscribed):
    got = {t: [] for t in topics}
    chans, subs, ids = {}, {}, {}
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        try:
            async with asyncio.timeout(timeout):
                async for frame in ws:
                    if isinstance(frame, str):
                        msg = json.loads(frame)
                        if msg["op"] == "status" and "nknown channel" in msg["message"]:
                            # the SDK may advertise a channel a moment before it accepts
                            # subscriptions to it: ask again
                            await asyncio.sleep(0.05)
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": sid, "channelId": cid} for sid, cid in ids.items()
                                if cid == int(msg["message"].rsplit(" ", 1)[-1])]}))
                        if msg["op"] == "advertise":
                            new = []
                            for c in msg["channels"]:
                                if c["topic"] in got and c["topic"] not in subs.values():
                                    sid = len(subs) + 1
                                    subs[sid], chans[sid] = c["topic"], decoder(c)
                                    ids[sid] = c["id"]
                                    new.append({"id": sid, "channelId": c["id"]})
                            if new:
                                await ws.send(json.dumps({"op": "subscribe",
                                                          "subscriptions": new}))
                                if on_subscribed is not None and len(subs) == len(topics):
                                    on_subscribed()
                        continue
                    if frame[0] != MESSAGE_DATA:
                        continue
                    sid, log_time = struct.unpack_from("<IQ", frame, 1)
                    got[subs[sid]].append((log_time, chans[sid](frame[13:])))
        except (TimeoutError, websockets.ConnectionClosed):
            pass
    return got


def collect(url, topics, timeout=120.0, on_subscribed=None):
    """``{topic: [(log_time_ns, message), ...]}`` received from ``url`` until the server
    closes the connection or ``timeout`` [s] passes."""
    return asyncio.run(_collect(url, list(topics), timeout, on_subscribed))
