#!/usr/bin/env python3
"""Write the damaged and foreign recordings of the bad-input corpus.

Each file is a well-formed MCAP file (valid chunks, CRCs and index) whose
grainlogic messages carry one value a reader must refuse, or a file of
someone else's. Damage to the bytes themselves (cuts, flipped bits, hostile
sizes) needs no file: `tests/data/bad/recordings.tsv` lists it as edits of
the golden recording, applied by the test.

    grainlogic evaluate --scene tests/data/bad/recordings/tiny.toml \
        --record BASE.mcap --record-every 10
    python3 tools/make_bad_recordings.py BASE.mcap tests/data/bad/recordings/

Uses the PyPI packages in tools/requirements.txt. The expected error of
each file is in `tests/data/bad/recordings.tsv`.
"""
import math
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import Writer, CompressionType
from mcap_protobuf.decoder import DecoderFactory


def rewrite(base, out, change):
    """Copy `base` to `out`, passing each decoded message through
    `change(topic, message, index)`, which edits it in place and returns
    False to drop it."""
    with open(base, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        with open(out, "wb") as g:
            # The schemas once, in the data section: the corpus stays small.
            w = Writer(g, compression=CompressionType.ZSTD, repeat_schemas=False)
            w.start(profile="", library="grainlogic bad-input corpus")
            schema_ids = {}
            for sid, s in summary.schemas.items():
                schema_ids[sid] = w.register_schema(s.name, s.encoding, s.data)
            channel_ids = {}
            for cid, c in summary.channels.items():
                channel_ids[cid] = w.register_channel(
                    c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata
                )
            counts = {}
            for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                k = counts.get(channel.topic, 0)
                counts[channel.topic] = k + 1
                if change(channel.topic, decoded, k) is False:
                    continue
                w.add_message(
                    channel_ids[channel.id],
                    log_time=message.log_time,
                    data=decoded.SerializeToString(),
                    publish_time=message.publish_time,
                    sequence=message.sequence,
                )
            w.finish()


def on(topic_wanted, edit):
    def change(topic, m, k):
        if topic == topic_wanted:
            return edit(m, k)
        return True

    return change


def set_fields(**values):
    def edit(m, _k):
        for name, v in values.items():
            setattr(m, name, v)
        return True

    return edit


def nan_amplitude(m, _k):
    m.amplitude[0] = math.nan
    return True


def undriven(m, _k):
    for i in range(len(m.amplitude)):
        m.amplitude[i] = 0.0
    return True


def drop_late(m, k):
    return k < 40


def port_outside(m, _k):
    m.output = 99
    return True


def foreign(out):
    with open(out, "wb") as g:
        w = Writer(g, compression=CompressionType.ZSTD)
        w.start(profile="", library="someone else's logger")
        s = w.register_schema("robot.Pose", "jsonschema", b"{}")
        c = w.register_channel("/pose", "json", s)
        for k in range(10):
            w.add_message(c, log_time=k, data=b'{"x": %d}' % k, publish_time=k, sequence=k)
        w.finish()


def main():
    base, folder = Path(sys.argv[1]), Path(sys.argv[2])
    folder.mkdir(parents=True, exist_ok=True)
    damaged = {
        "window-above-one.mcap": on("/evaluation", set_fields(window=2.0)),
        "window-zero.mcap": on("/evaluation", set_fields(window=0.0)),
        "nan-omega.mcap": on("/evaluation", set_fields(omega=math.nan)),
        "negative-dt.mcap": on("/evaluation", set_fields(dt=-0.01)),
        "nan-amplitude.mcap": on("/case/10/drive", nan_amplitude),
        "undriven-case.mcap": on("/case/01/drive", undriven),
        "short-drive.mcap": on("/case/11/drive", drop_late),
        "port-outside.mcap": on("/packing", port_outside),
        "genome-not-bits.mcap": on("/scene", set_fields(genome="x" * 12)),
        "future-schema.mcap": on("/scene", set_fields(schema_version=99)),
        "no-scene.mcap": on("/scene", lambda m, k: False),
        "scene-not-toml.mcap": on("/scene", set_fields(toml="[lattice\nrows = ")),
    }
    for name, change in damaged.items():
        rewrite(base, folder / name, change)
    foreign(folder / "foreign.mcap")


if __name__ == "__main__":
    main()
