#!/usr/bin/env bash
# Render synthetic performances for several seeds, extract them with no offset hint, and print
# `apfd eval` against the rendered truth. Usage: scripts/eval_synthetic.sh [SECONDS] [SEEDS...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}; shift || true
seeds=${*:-1 2 3}
out=${APFD_EVAL_DIR:-data/eval-synthetic}
for seed in $seeds; do
  dir="$out/seed-$seed"
  .venv/bin/apfd sample --out "$dir" --seed "$seed" --seconds "$seconds" >/dev/null
  .venv/bin/apfd extract "$dir/video.mp4" --midi "$dir/midi.mid" --out "$dir/pred" --video-id "synth-$seed"
  echo "== seed $seed =="
  .venv/bin/apfd eval "$dir/pred/notes.parquet" "$dir/truth.parquet"
done
