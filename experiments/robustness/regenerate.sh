#!/usr/bin/env bash
# Regenerate experiments/robustness/results/: every sweep here, and the margins of those with a
# [margin] table. Full trial outputs go to runs/robustness/ (not committed); the summaries are copied.
# Usage: bash experiments/robustness/regenerate.sh [WORKERS]
set -euo pipefail
cd "$(dirname "$0")/../.."
workers="${1:-$(nproc)}"
results=experiments/robustness/results
mkdir -p "$results"
for file in experiments/robustness/*.toml; do
  name=$(basename "$file" .toml)
  rm -rf "runs/robustness/$name" "runs/robustness/${name}_margins"
  nlmpc-mj sweep "$file" --out "runs/robustness/$name" --workers "$workers" --rrd none
  mkdir -p "$results/$name"
  cp "runs/robustness/$name/summary.md" "$results/$name/summary.md"
  cp runs/robustness/"$name"/*.png "$results/$name/" 2>/dev/null || true
  if grep -q '^\[margin\]' "$file"; then
    nlmpc-mj margin "$file" --out "runs/robustness/${name}_margins" --workers "$workers"
    cp "runs/robustness/${name}_margins/margins.md" "$results/$name/margins.md"
    cp "runs/robustness/${name}_margins/margins.png" "$results/$name/margins.png"
  fi
done
