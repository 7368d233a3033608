"""Checks an MCAP file written by `export --mcap` with the official `mcap` reader (PyPI).

usage: check_mcap.py FILE EXPECTED_COUNTS_JSON

Every channel has a schema (JSON Schema, with a name); every message decodes as JSON; the
message count per topic equals the expected one (from the recording); log times are monotonic
per channel; the summary's statistics agree with what was read.
"""

import json
import sys

from mcap.reader import make_reader


def main() -> int:
    path, expected = sys.argv[1], json.loads(sys.argv[2])
    counts = {}
    last = {}
    problems = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            problems.append("no summary section")
        else:
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                if schema is None or ch.schema_id == 0:
                    problems.append(f"channel {ch.topic} has no schema")
                elif schema.encoding != "jsonschema" or not schema.name:
                    problems.append(f"channel {ch.topic}: schema {schema.name!r} encoding {schema.encoding!r}")
                else:
                    json.loads(schema.data)
                if ch.message_encoding != "json":
                    problems.append(f"channel {ch.topic}: message encoding {ch.message_encoding!r}")
        f.seek(0)
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            t = channel.topic
            counts[t] = counts.get(t, 0) + 1
            if schema is None:
                problems.append(f"{t}: a message without a schema")
            json.loads(message.data)
            if t in last and message.log_time < last[t]:
                problems.append(f"{t}: log time went back at message {counts[t]}")
            last[t] = message.log_time
        if summary is not None and summary.statistics is not None:
            if summary.statistics.message_count != sum(counts.values()):
                problems.append("statistics message count differs from the messages read")
    for t, n in expected.items():
        if counts.get(t, 0) != n:
            problems.append(f"{t}: {counts.get(t, 0)} messages, expected {n}")
    for t in counts:
        if t not in expected:
            problems.append(f"unexpected topic {t}")
    if problems:
        print("\n".join(problems))
        return 1
    print(f"mcap check: ok, {sum(counts.values())} messages on {len(counts)} channels")
    return 0


if __name__ == "__main__":
    sys.exit(main())
