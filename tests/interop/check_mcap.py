"""Checks an MCAP file written by `export --mcap` with the official `mcap` reader (PyPI).

usage: check_mcap.py FILE EXPECTED_COUNTS_JSON [--ros2]

Every channel has a schema (JSON Schema, with a name; with --ros2 a ros2msg schema and CDR
messages); every message decodes (as JSON; with --ros2 by two independent ROS 2 decoders,
mcap-ros2-support from the schema text and rosbags from its own Jazzy type store, which must
agree); the message count per topic equals the expected one (from the recording); log times
are Unix nanoseconds of the last day and monotonic per channel; the chunks are zstd-compressed;
the summary has the channel and chunk indexes and statistics that agree with what was read;
a `pioneer` metadata record names the robot and the scenario.
"""

import json
import sys
import time

from mcap.reader import make_reader

DAY_NS = 86_400 * 10**9


def ros2_decoders():
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.typesys import Stores, get_typestore

    return DecoderFactory(), get_typestore(Stores.ROS2_JAZZY)


def same(a, b, path=""):
    """Whether two decoded ROS messages (mcap_ros2's and rosbags') hold the same values."""
    if isinstance(a, (int, float, str)):
        return a == b or (isinstance(a, float) and a != a and b != b)
    if isinstance(a, list) or hasattr(b, "tolist"):
        b = b.tolist() if hasattr(b, "tolist") else list(b)
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    fields = [f for f in dir(a) if not f.startswith("_") and not callable(getattr(a, f))]
    return all(same(getattr(a, f), getattr(b, f)) for f in fields if hasattr(b, f))


def main() -> int:
    path, expected = sys.argv[1], json.loads(sys.argv[2])
    ros2 = "--ros2" in sys.argv[3:]
    factory, store = ros2_decoders() if ros2 else (None, None)
    decoders = {}
    now = time.time_ns()
    counts = {}
    last = {}
    problems = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            problems.append("no summary section")
        else:
            want_schema, want_msg = ("ros2msg", "cdr") if ros2 else ("jsonschema", "json")
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                if schema is None or ch.schema_id == 0:
                    problems.append(f"channel {ch.topic} has no schema")
                elif schema.encoding != want_schema or not schema.name:
                    problems.append(f"channel {ch.topic}: schema {schema.name!r} encoding {schema.encoding!r}")
                elif not ros2:
                    json.loads(schema.data)
                if ch.message_encoding != want_msg:
                    problems.append(f"channel {ch.topic}: message encoding {ch.message_encoding!r}")
            if not summary.chunk_indexes:
                problems.append("no chunk index")
            for ci in summary.chunk_indexes:
                if ci.compression != "zstd":
                    problems.append(f"a chunk compressed with {ci.compression!r}, not zstd")
            if not summary.channels:
                problems.append("no channels in the summary")
        f.seek(0)
        header = make_reader(f).get_header()
        if header.profile != ("ros2" if ros2 else ""):
            problems.append(f"profile {header.profile!r}")
        f.seek(0)
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
        p = meta.get("pioneer")
        if p is None:
            problems.append(f"no pioneer metadata record: {list(meta)}")
        elif not p.get("robot") or not p.get("scenario") or p.get("time_base") != "unix":
            problems.append(f"metadata {p}")
        f.seek(0)
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            t = channel.topic
            counts[t] = counts.get(t, 0) + 1
            if schema is None:
                problems.append(f"{t}: a message without a schema")
            if ros2:
                if schema.id not in decoders:
                    decoders[schema.id] = factory.decoder_for("cdr", schema)
                ours = decoders[schema.id](message.data)
                theirs = store.deserialize_cdr(message.data, schema.name)
                if not same(ours, theirs):
                    problems.append(f"{t}: mcap-ros2-support and rosbags disagree on message {counts[t]}")
                if counts[t] == 1:
                    print(f"{t} ({schema.name}): {theirs}"[:400])
            else:
                body = json.loads(message.data)
                # a Foxglove message's own stamp is on the Unix clock, as its log time is
                if isinstance(body, dict) and isinstance(body.get("timestamp"), dict):
                    st = body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"]
                    if abs(st - message.publish_time) > 10**9:
                        problems.append(f"{t}: timestamp {st} is not the publish time {message.publish_time}")
            for what, v in (("log", message.log_time), ("publish", message.publish_time)):
                if not now - DAY_NS < v < now + 3_600 * 10**9:
                    problems.append(f"{t}: {what} time {v} is not a Unix time of the last day")
                    break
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
        print("\n".join(problems[:30]))
        return 1
    print(f"mcap check: ok, {sum(counts.values())} messages on {len(counts)} channels")
    return 0


if __name__ == "__main__":
    sys.exit(main())
