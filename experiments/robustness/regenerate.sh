#!/usr/bin/env bash
# Regenerate experiments/robustness/results/: every sweep here and in tracking/, and the margins of those
# with a [margin] table. Full trial outputs go to runs/robustness/ (not committed); the summaries, figures
# and margins are copied. The wall time of each step and of the whole run goes to results/wall_time.md.
# Usage: bash experiments/robustness/regenerate.sh [WORKERS]
set -euo pipefail
cd "$(dirname "$0")/../.."
workers="${1:-$(nproc)}"
results=experiments/robustness/results
mkdir -p "$results"
times=$(mktemp)
start_all=$(date +%s)
for file in experiments/robustness/*.toml experiments/robustness/tracking/*.toml; do
  name=$(basename "$file" .toml)
  case "$file" in */tracking/*) sub="tracking/$name" ;; *) sub="$name" ;; esac
  rm -rf "runs/robustness/$sub" "runs/robustness/${sub}_margins"
  start=$(date +%s)
  nlmpc-mj sweep "$file" --out "runs/robustness/$sub" --workers "$workers" --rrd none 2>/dev/null | tail -n 1
  echo "| sweep $sub | $(( $(date +%s) - start )) |" >>"$times"
  mkdir -p "$results/$sub"
  cp "runs/robustness/$sub/summary.md" "$results/$sub/summary.md"
  cp runs/robustness/"$sub"/*.png "$results/$sub/" 2>/dev/null || true
  if grep -q '^\[margin\]' "$file"; then
    start=$(date +%s)
    nlmpc-mj margin "$file" --out "runs/robustness/${sub}_margins" --workers "$workers"
    echo "| margin $sub | $(( $(date +%s) - start )) |" >>"$times"
    for out in margins.md margins.png margins.json; do
      cp "runs/robustness/${sub}_margins/$out" "$results/$sub/$out"
    done
  fi
done
{
  echo "# Regeneration wall time"
  echo
  echo "\`bash experiments/robustness/regenerate.sh $workers\` on $(nproc) cores: $(( $(date +%s) - start_all )) s in all."
  echo
  echo "| step | wall time [s] |"
  echo "|---|---|"
  cat "$times"
} >"$results/wall_time.md"
rm -f "$times"
