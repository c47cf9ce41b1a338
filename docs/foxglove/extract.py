"""Copies the Foxglove channels (topics starting with "/") of a flight log into a new MCAP,
schemas and messages unchanged: the shipped example log (docs/foxglove/example.mcap) is made
this way from a SITL flight log.

    .venv/bin/python docs/foxglove/extract.py LOG.mcap OUT.mcap
"""

import sys

from mcap.reader import make_reader
from mcap.writer import Writer


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, dst = sys.argv[1:]
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(out)
        w.start(profile="", library="remora docs/foxglove/extract.py")
        schemas, channels = {}, {}
        for c in summary.channels.values():
            if not c.topic.startswith("/"):
                continue
            s = summary.schemas[c.schema_id]
            if s.id not in schemas:
                schemas[s.id] = w.register_schema(s.name, s.encoding, s.data)
            channels[c.id] = w.register_channel(c.topic, c.message_encoding, schemas[s.id], c.metadata)
        n = 0
        for _, c, m in reader.iter_messages(log_time_order=False):
            if c.id in channels:
                w.add_message(channels[c.id], m.log_time, m.data, m.publish_time, m.sequence)
                n += 1
        w.finish()
    print(f"{dst}: {n} messages on {len(channels)} channels")


if __name__ == "__main__":
    main()
