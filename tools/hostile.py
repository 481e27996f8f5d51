#!/usr/bin/env python3
"""Throw thousands of hostile inputs at the grainlogic binary and count what
goes wrong: panics, crashes (killed by a signal), hangs, silently wrong
results (exit 0 with a non-finite number printed as a result) and unclear
errors (a refusal that names neither the input's file nor the field, flag
or value at fault).

The inputs are made here, at random from a seed, not taken from the
project's committed corpus (tests/data/bad/): scene mutations of every
preset (each key set to hostile values, keys dropped and added), genomes,
byte-level damage to recordings, fitness expressions, flags and checkpoint
edits of a real run.

    python3 tools/hostile.py --bin target/release/grainlogic [--seed 1] \
        [--out hostile-report.json] [--jobs 2]

Prints the counts per kind of input and outcome, lists every failure, and
exits non-zero if any input panicked, crashed, hung or gave a wrong result.
"""
import argparse
import json
import math
import os
import random
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PRESETS = sorted(p.stem for p in (ROOT / "src/scene/presets").glob("*.toml"))
TIMEOUT = 60.0

HOSTILE_NUMBERS = [
    "nan", "inf", "-inf", "-1", "0", "-0.0", "1e308", "-1e308", "1e-320", "18446744073709551615",
    "9223372036854775807", "-9223372036854775808", "4294967296", "1e400", "0.5", "2", "3.0e9",
]
HOSTILE_OTHER = ['"text"', '""', "[]", "[1, 2, 3]", "{}", "true", '"nan"', "[nan, nan]", "[0, -1]"]


def toml_lines(text):
    """(section, key, line index) of every `key = value` line."""
    section, out = "", []
    for i, line in enumerate(text.splitlines()):
        s = line.strip()
        if s.startswith("["):
            section = s.strip("[]")
        elif "=" in s and not s.startswith("#"):
            out.append((section, s.split("=", 1)[0].strip(), i))
    return out


def scene_inputs(rng, n):
    cases = []
    for preset in PRESETS:
        text = (ROOT / "src/scene/presets" / f"{preset}.toml").read_text()
        lines = text.splitlines()
        for section, key, i in toml_lines(text):
            values = HOSTILE_NUMBERS + HOSTILE_OTHER
            for v in rng.sample(values, 6):
                new = list(lines)
                new[i] = f"{key} = {v}"
                cases.append((preset, f"{section}.{key}", v, "\n".join(new) + "\n"))
            new = list(lines)
            del new[i]
            cases.append((preset, f"{section}.{key}", "(removed)", "\n".join(new) + "\n"))
        cases.append((preset, "(extra)", "bogus = 1", text + "\n[bogus]\nvalue = 1\n"))
        cases.append((preset, "(cut)", "half", text[: len(text) // 2]))
        cases.append((preset, "(binary)", "bytes", "\x00\xff\xfe garbage"))
    rng.shuffle(cases)
    return cases[:n]


def genome_inputs(rng, n):
    out = []
    alphabet = "01x2 \t-é"
    for _ in range(n):
        preset = rng.choice(PRESETS)
        k = rng.choice([0, 1, 29, 31, 60, 1000, 30])
        g = "".join(rng.choice(alphabet if rng.random() < 0.5 else "01") for _ in range(k))
        if k == 30 and set(g) <= {"0", "1"}:
            g = g[:-1] + "x"
        out.append((preset, g))
    return out


def damage(rng, data):
    b = bytearray(data)
    kind = rng.choice(["flip", "cut", "u64", "u32", "splice", "zero", "append"])
    if kind == "flip":
        for _ in range(rng.randint(1, 16)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == "cut":
        b = b[: rng.randrange(len(b))]
    elif kind in ("u64", "u32"):
        at = rng.randrange(len(b) - 8)
        v = rng.choice([0, 1, 2**31, 2**32 - 1, 2**63, 2**64 - 1, len(b), len(b) * 1000])
        if kind == "u64":
            b[at:at + 8] = struct.pack("<Q", v % 2**64)
        else:
            b[at:at + 4] = struct.pack("<I", v % 2**32)
    elif kind == "splice":
        a, c = sorted(rng.sample(range(len(b)), 2))
        b = b[:a] + b[c:]
    elif kind == "zero":
        a = rng.randrange(len(b))
        b[a:a + rng.randint(1, 4096)] = bytes(min(4096, len(b) - a))[: len(b[a:a + 4096])]
    else:
        b += bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
    return kind, bytes(b)


EXPRESSIONS = [
    "G11/(G10+G01)", "1/0", "0/0", "math::ln(0)", "math::ln(-1)", "sqrt(-1)", "G11^1e9", "G99", "gain(11, -1)",
    "gain(11, nan)", "gain(11, 1e308)", "G11 +", "((((((((((G11", "G11 " * 200, "", " ", "band_gap", "max(G11)",
    "G11 == G10", "if(G11, 1)", "1e308*1e308", "-1e308*1e308", "G11/G11", "fitness", "G11; G10",
]

FLAGS = [
    ["evaluate", "--twin", "-1e-12"], ["evaluate", "--twin", "nan"], ["evaluate", "--tolerance", "0"],
    ["evaluate", "--tolerance", "nan"], ["evaluate", "--tolerance", "-1"], ["evaluate", "--record-every", "0"],
    ["evaluate", "--record-every", "18446744073709551616"], ["evaluate", "--genome", ""], ["evaluate", "--format", "xml"],
    ["random-search", "--samples", "0"], ["random-search", "--samples", "18446744073709551615"],
    ["random-search", "--samples", "-5"], ["evolve", "--population", "0"], ["evolve", "--population", "1"],
    ["evolve", "--population", "18446744073709551615"], ["evolve", "--generations", "0"],
    ["evolve", "--replicates", "100000000"], ["evolve", "--seed", "-1"], ["analyse", "--omega", "nan"],
    ["analyse", "--omega", "-7"], ["analyse", "--omega", "inf"], ["analyse", "--omega", "1e308"],
    ["analyse", "--estimator", "fft"], ["rescore", "--top", "-1"], ["rescore", "--top", "0"],
    ["bench", "accuracy", "--genomes", "0"], ["bench", "nothing"], ["scene", "show", "no-such-scene"],
    ["report", "/no/such/folder"], ["evaluate", "--scene", "/dev/null"], ["evaluate", "--scene", "/"],
    ["evaluate", "--scene", "/proc/self/mem"], ["evaluate", "--scene", "/dev/zero"],
]


def run(binary, args, cwd):
    try:
        p = subprocess.run([binary, *args], cwd=cwd, capture_output=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        return "hang", "", ""
    out = p.stdout.decode("utf-8", "replace")
    err = p.stderr.decode("utf-8", "replace")
    if p.returncode < 0:
        return f"crash (signal {-p.returncode})", out, err
    if p.returncode == 101 or "panicked" in err:
        return "panic", out, err
    if p.returncode == 0:
        return "ok", out, err
    return "refused", out, err


NON_FINITE_TEXT = re.compile(r"(?<![A-Za-z])(NaN|-?inf)(?![A-Za-z])")


def numbers_finite(value, path=""):
    """The first result number of a JSON output that is not finite (serde
    writes NaN and infinities as null), or None."""
    if isinstance(value, dict):
        for k, v in value.items():
            if k in ("gains", "fitness", "value", "new_fitness") and v is None:
                return f"{path}.{k}"
            bad = numbers_finite(v, f"{path}.{k}")
            if bad:
                return bad
    elif isinstance(value, list):
        for i, v in enumerate(value):
            bad = numbers_finite(v, f"{path}[{i}]")
            if bad:
                return bad
    elif isinstance(value, float) and not math.isfinite(value):
        return path
    elif path.split(".")[-2:-1] == ["gains"] and value is None:
        return path
    return None


def judge(kind, args, outcome, out, err, names):
    """The verdict on one run: ok, refused, or a failure kind."""
    if outcome in ("hang", "panic") or outcome.startswith("crash"):
        return outcome
    if outcome == "ok":
        # A result printed: every number in it must be finite.
        try:
            doc = json.loads(out)
        except ValueError:
            doc = None
        if doc is not None:
            bad = numbers_finite(doc)
            if bad is None and isinstance(doc, dict):
                gains = doc.get("gains") or {}
                bad = next((k for k, v in gains.items() if v is None), None)
            if bad:
                return f"wrong (non-finite {bad} printed)"
        elif NON_FINITE_TEXT.search(out):
            return "wrong (non-finite result printed)"
        return "ok"
    if not any(n and n.lower() in err.lower() for n in names):
        return "unclear error"
    return "refused"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="hostile-report.json")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    a = ap.parse_args()
    binary = str(Path(a.bin).resolve())
    rng = random.Random(a.seed)
    work = Path(tempfile.mkdtemp(prefix="grainlogic-hostile-"))
    jobs = []  # (kind, description, args, names that the error must contain one of)

    for k, (preset, key, value, text) in enumerate(scene_inputs(rng, 1400)):
        f = work / f"scene-{k}.toml"
        f.write_text(text, encoding="utf-8", errors="surrogateescape")
        names = [str(f), key.split(".")[-1], value] if key.startswith("(") is False else [str(f)]
        jobs.append(("scene", f"{preset} {key} = {value}", ["evaluate", "--scene", str(f), "--format", "json"], names))

    for preset, g in genome_inputs(rng, 500):
        jobs.append(("genome", f"{preset} {g!r}", ["evaluate", "--scene", preset, "--genome", g], ["genome"]))

    sources = [ROOT / "recordings/golden/golden-v1.mcap", ROOT / "recordings/golden/golden-v1-drive-output.mcap"]
    blobs = [s.read_bytes() for s in sources]
    for k in range(1500):
        how, data = damage(rng, blobs[k % 2])
        f = work / f"rec-{k}.mcap"
        f.write_bytes(data)
        cmd = rng.choice([["rescore", "--fitness", "G11", "--format", "json"], ["analyse", "--format", "json"]])
        jobs.append(("recording", f"{how} of {sources[k % 2].name}", [*cmd[:1], str(f), *cmd[1:]], [str(f)]))

    golden = str(sources[1])
    for e in EXPRESSIONS:
        for fmt in ["table", "json"]:
            jobs.append(("expression", repr(e), ["rescore", golden, "--fitness", e, "--format", fmt], ["fitness", e]))
    for _ in range(250):
        toks = rng.sample(["G11", "G10", "G01", "+", "-", "*", "/", "(", ")", "1e308", "0", "nan", "math::ln",
                           "gain(11, 7)", "^", "-1", "band_gap"], rng.randint(1, 7))
        e = " ".join(toks)
        jobs.append(("expression", repr(e), ["rescore", golden, "--fitness", e, "--format", "json"], ["fitness", e]))

    for flags in FLAGS:
        for extra in ([], ["--scene", "and-stiffness"]):
            args = list(flags)
            if flags[0] in ("analyse", "rescore"):
                args.insert(1, golden)
            if flags[0] in ("random-search", "evolve"):
                args += ["--out", str(work / f"flags-{len(jobs)}")]
            if extra and flags[0] in ("evaluate", "random-search", "evolve"):
                args += extra
            names = [f for f in flags[1:] if f.startswith("--")] + flags[1:] + ["scene", "folder", "subcommand"]
            jobs.append(("flag", " ".join(flags), args, names))

    # Checkpoint edits of a real run, one copy of the run each.
    base = work / "run"
    evolve = ["evolve", "--scene", "and-stiffness", "--population", "6", "--generations", "6", "--replicates", "1"]
    subprocess.run([binary, *evolve, "--stop-after", "2", "--out", str(base)], capture_output=True, check=True)
    ckpt = json.loads((base / "replicate-0/checkpoint.json").read_text())
    fields = sorted(ckpt)
    values = [None, -1, 0, 2**64, 1e308, "x", [], {}, "crc32:deadbeef", True]
    for k in range(250):
        d = work / f"ckpt-{k}"
        shutil.copytree(base, d)
        c = json.loads(json.dumps(ckpt))
        field = rng.choice(fields)
        v = rng.choice(values)
        if field == "population" and c["population"] and rng.random() < 0.5:
            c["population"][rng.randrange(len(c["population"]))][rng.choice(["genome", "fitness", "age", "id"])] = v
        else:
            c[field] = v
        text = json.dumps(c)
        if rng.random() < 0.2:
            text = text[: rng.randrange(len(text))]
        (d / "replicate-0/checkpoint.json").write_text(text)
        jobs.append(("checkpoint", f"{field} = {v!r}", [*evolve, "--resume", "--out", str(d)], ["checkpoint.json"]))

    # What the undamaged recordings give: a damaged one that is read must
    # give the same gains, or it is a silently wrong result.
    truth = {}
    for src in sources:
        doc = json.loads(subprocess.run([binary, "analyse", str(src), "--format", "json"], capture_output=True,
                                        check=True).stdout)
        truth[src.name] = doc["gains"]

    def one(job):
        kind, what, args, names = job
        outcome, out, err = run(binary, args, work)
        verdict = judge(kind, args, outcome, out, err, names)
        if kind == "recording" and verdict == "ok":
            doc = json.loads(out)
            gains = doc[0]["gains"] if isinstance(doc, list) and doc else doc.get("gains") if isinstance(doc, dict) else None
            if gains != truth[what.split(" of ")[-1]]:
                verdict = "wrong (gains differ from the undamaged file's)"
        return {"kind": kind, "input": what, "args": args, "verdict": verdict, "stderr": err[-600:]}

    with ThreadPoolExecutor(max_workers=a.jobs) as pool:
        results = list(pool.map(one, jobs))

    counts = {}
    for r in results:
        counts.setdefault(r["kind"], {}).setdefault(r["verdict"], 0)
        counts[r["kind"]][r["verdict"]] += 1
    bad = [r for r in results if r["verdict"] not in ("ok", "refused")]
    report = {"seed": a.seed, "inputs": len(results), "counts": counts, "failures": bad}
    Path(a.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"{len(results)} hostile inputs (seed {a.seed})")
    for kind, c in sorted(counts.items()):
        print(f"  {kind:11} " + ", ".join(f"{v} {k}" for k, v in sorted(c.items())))
    for r in bad:
        print(f"{r['verdict']}: {r['kind']} {r['input']}\n    {' '.join(r['args'])}\n    {r['stderr'][-300:]!r}")
    shutil.rmtree(work, ignore_errors=True)
    serious = [r for r in bad if r["verdict"] != "unclear error"]
    sys.exit(1 if serious else 0)


if __name__ == "__main__":
    main()
