#!/usr/bin/env python3
"""Independent MCAP check (the `mcap` PyPI package, as Foxglove's own library):
prints 'frames=<n> schema=<encoding> msg=<encoding> hook_unit=<unit> summary=<yes|no>'."""
import json
import sys

from mcap.reader import NonSeekingReader, make_reader

path = sys.argv[1]
frames = 0
schema_enc = msg_enc = unit = "?"
with open(path, "rb") as f:
    try:
        reader = make_reader(f)
        summary = reader.get_summary() is not None
    except Exception:
        summary = False
with open(path, "rb") as f:
    try:
        for schema, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
            if channel.topic == "/rig/frame":
                frames += 1
                schema_enc = schema.encoding
                msg_enc = channel.message_encoding
                unit = channel.metadata.get("units.wt002_hook_N", "?")
                json.loads(message.data)
    except Exception as e:  # a cut file ends in an error after its last chunk
        print(f"error={type(e).__name__}", file=sys.stderr)
print(f"frames={frames} schema={schema_enc} msg={msg_enc} hook_unit={unit} summary={'yes' if summary else 'no'}")
