#!/usr/bin/env bash
# Gates that stay gates: for each AND/XOR preset, AFPO under the paper
# numerics and under the matching -steady preset, and every paper-numerics
# replicate's best re-scored in steady state. Writes OUT/table.md (the
# README's table) and leaves each evolution's folder under OUT.
#
#   tools/steady-results.sh [OUT]        (default out/steady-results)
#
# Environment: GRAINLOGIC (the binary; default target/release/grainlogic),
# POPULATION (default 50), GENERATIONS_PAPER (default 200),
# GENERATIONS_MASS and GENERATIONS_STIFFNESS (the steady evolutions'
# generations; default 200, the paper's budget), PRESETS (default all four:
# "and-mass xor-mass and-stiffness xor-stiffness"). Each evolution resumes
# from its checkpoints when run again into the same folder.
set -euo pipefail

bin=${GRAINLOGIC:-target/release/grainlogic}
out=${1:-out/steady-results}
population=${POPULATION:-50}
gen_paper=${GENERATIONS_PAPER:-200}
gen_mass=${GENERATIONS_MASS:-200}
gen_stiffness=${GENERATIONS_STIFFNESS:-200}
presets=${PRESETS:-"and-mass xor-mass and-stiffness xor-stiffness"}

[ -x "$bin" ] || { echo "no binary at $bin: cargo build --release first" >&2; exit 2; }
mkdir -p "$out"

evolve() { # scene generations folder
    local resume=()
    [ -d "$3" ] && ls "$3"/replicate-*/checkpoint.json >/dev/null 2>&1 && resume=(--resume)
    "$bin" evolve --scene "$1" --population "$population" --generations "$2" --out "$3" "${resume[@]}" \
        --format json >"$3.json"
}

for p in $presets; do
    case $p in *-mass) gen=$gen_mass ;; *) gen=$gen_stiffness ;; esac
    echo "== $p: paper numerics, $gen_paper generations" >&2
    evolve "$p" "$gen_paper" "$out/$p"
    echo "== $p-steady: $gen generations" >&2
    evolve "$p-steady" "$gen" "$out/$p-steady"
    # Each paper-numerics replicate's best, re-scored in steady state.
    for r in "$out/$p"/replicate-*/result.json; do
        g=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["result"]["best"]["genome"])' "$r")
        "$bin" evaluate --scene "$p-steady" --genome "$g" --format json >"${r%/result.json}/steady.json"
    done
done

python3 - "$out" "$population" "$gen_paper" "$gen_mass" "$gen_stiffness" $presets >"$out/table.md.tmp" <<'EOF'
import json, sys, glob, os
out, population, gp, gm, gs, *presets = sys.argv[1:]
print("| preset | paper numerics: best of 3 (P = %s, %s generations) | re-scored in steady state | steady: best of 3 (generations) | its cases | its design |" % (population, gp))
print("|---|---|---|---|---|---|")
for p in presets:
    paper = [json.load(open(f))["result"] for f in sorted(glob.glob(f"{out}/{p}/replicate-*/result.json"))]
    rescored = [json.load(open(f)) for f in sorted(glob.glob(f"{out}/{p}/replicate-*/steady.json"))]
    steady = [json.load(open(f))["result"] for f in sorted(glob.glob(f"{out}/{p}-steady/replicate-*/result.json"))]
    pb = max(paper, key=lambda r: r["best"]["fitness"])
    rs = ", ".join("%.2f" % e["fitness"]["value"] for e in rescored)
    sb = max(steady, key=lambda r: r["best"]["fitness"])
    ev = json.load(open(f"{out}/{p}-steady/replicate-{sb['replicate']}/best.json"))["evaluation"]
    cases = ", ".join(f"{k} {v['status']}" for k, v in sorted((ev.get("steady") or {}).items()))
    gains = ", ".join(f"{k} {v:.4f}" for k, v in sorted(ev["gains"].items()))
    gen = gm if p.endswith("-mass") else gs
    print(f"| `{p}` | {pb['best']['fitness']:.2f} | {rs} | {sb['best']['fitness']:.2f} ({gen}) | {cases} | `{sb['best']['genome']}` ({gains}) |")
EOF
mv "$out/table.md.tmp" "$out/table.md"
cat "$out/table.md"
