#!/usr/bin/env python3
"""Decode a grainlogic recording without grainlogic and recompute G11.

Uses only PyPI packages: mcap, mcap-protobuf-support (which builds the
message classes from the FileDescriptorSet stored in the file) and numpy.
The gain is the paper estimator (docs/model.md, section 6): the magnitude spectrum of
the second half of the samples, interpolated linearly at the drive
frequency, output over the sum of the driven inputs. A recording of the
steady estimator is read from its solves (/case/11/orbit): each one's
Fourier coefficient at the drive over the driven inputs' amplitudes, a
periodic orbit's extrapolated level by level (Richardson, second order),
an aperiodic case's averaged over its periods.

    python3 tools/decode_recording.py FILE.mcap [--json]

Prints G11 as recomputed here and as recorded, and exits non-zero if they
differ by more than 1e-9 relative.
"""
import json
import sys

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def paper_amplitude(s, dt, omega, window=0.5):
    m = int(len(s) * window)
    tail = np.asarray(s[len(s) - m:], dtype=np.float64)
    mag = np.abs(np.fft.fft(tail)) / m
    w = 2.0 * np.pi * np.arange(m // 2 + 1) / (m * dt)
    mag = mag[: m // 2 + 1]
    k = next(k for k in range(1, len(w)) if w[k] > omega)
    return mag[k - 1] + (mag[k] - mag[k - 1]) * ((omega - w[k - 1]) / (w[k] - w[k - 1]))


def steady_gain(orbits, omega, dt):
    """G11 from a case's solves (schemas/grainlogic/v1/grainlogic.proto,
    Orbit), at the drive's first frequency `omega`; `dt` is the first
    solve's step."""
    orbits = sorted(orbits, key=lambda m: m.level)
    driven = sum(a for a in orbits[0].amplitude if a > 0)
    # The drive's harmonic of the orbit's period (1 unless the drive has
    # several components, whose common period is longer).
    harmonic = round(omega * orbits[0].steps_per_period * dt / (2.0 * np.pi))

    def gain(o, periods, signal):
        x = np.fft.fft(np.asarray(signal, dtype=np.float64))
        return 2.0 * abs(x[harmonic * periods]) / len(signal) / driven

    first = orbits[0]
    if first.status == "aperiodic":
        n = first.steps_per_period
        per = [gain(first, 1, first.output[k * n:(k + 1) * n]) for k in range(first.periods)]
        return float(np.mean(per))
    g = coarse = gain(first, first.periods, first.output)
    for o in orbits[1:]:
        fine = gain(o, 1, o.output)
        g = fine + (fine - coarse) / 3.0
        coarse = fine
    return g


def main():
    path = sys.argv[1]
    topics = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, []).append(decoded)
    evaluation = topics["/evaluation"][0]
    packing = topics["/packing"][0]
    frames = sorted(topics["/case/11/frames"], key=lambda m: m.step)
    drives = sorted(topics["/case/11/drive"], key=lambda m: m.step)
    out = packing.output
    output = np.array([(fr.y if packing.direction == "y" else fr.x)[out] for fr in frames])
    dt = evaluation.dt * max(evaluation.record_every, 1)
    omega = evaluation.omega
    denom = 0.0
    for k in range(len(drives[0].particle)):
        if drives[0].amplitude[k] > 0:
            denom += paper_amplitude([d.position[k] for d in drives], dt, omega, evaluation.window)
    if evaluation.estimator == "steady":
        g11 = steady_gain(topics["/case/11/orbit"], omega, evaluation.dt)
    else:
        g11 = paper_amplitude(output, dt, omega, evaluation.window) / denom
    recorded = evaluation.gains["G11"]
    result = {
        "G11": float(g11),
        "recorded_G11": recorded,
        "frames": len(frames),
        "particles": len(frames[0].x),
        "topics": sorted(topics),
    }
    if "--json" in sys.argv:
        print(json.dumps(result))
    else:
        print(f"G11 recomputed with numpy: {g11:.15g}")
        print(f"G11 recorded:              {recorded:.15g}")
    rel = abs(g11 - recorded) / abs(recorded)
    sys.exit(0 if rel < 1e-9 else 1)


if __name__ == "__main__":
    main()
