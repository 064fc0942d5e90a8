"""Reads an MCAP file crowntwin wrote with the official mcap Python reader and checks it."""
import json
import sys

from mcap.reader import make_reader

path = sys.argv[1]
with open(path, "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    assert "/rig/log" in topics, topics
    assert topics["/rig/log"].metadata.get("unit.wt002_hook_N") == "N"
    n = 0
    for schema, channel, message in reader.iter_messages(topics=["/rig/log"]):
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        row = json.loads(message.data)
        assert "wt002_hook_N" in row and "t_s" in row
        n += 1
    assert n > 1000, n
print(f"official mcap reader: {path}: {n} messages on /rig/log, topics {sorted(topics)}")
