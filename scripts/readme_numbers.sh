#!/usr/bin/env bash
# Regenerates every table quoted in README.md into runs/readme/ (ideal plant unless noted).
# Usage: bash scripts/readme_numbers.sh [--bench]
set -euo pipefail
cd "$(dirname "$0")/.."
out=runs/readme
mkdir -p "$out"
python scripts/reproduce_paper.py > "$out/paper.md"
# Communication efficiency: the shipped tuned scenarios against periodic Delta = 0.1 s
for sc in cournot_efficient coverage_efficient; do
  base=${sc%_efficient}; [ "$base" = cournot ] && base=cournot_paper
  robots-nash sweep "scenarios/$sc.toml" --grid communication.scheme=event --set simulation.plant=ideal \
    --set simulation.duration_s=120 --out "$out/$sc" > /dev/null
  # the periodic reference uses the base scenario's gains (paper's k, alpha for Cournot)
  robots-nash sweep "scenarios/$base.toml" --grid communication.scheme=event --set simulation.plant=ideal \
    --set simulation.duration_s=120 --out "$out/$base-default" > /dev/null
done
# The search that found them
robots-nash sweep scenarios/cournot_paper.toml --grid rule.k=2.5,3,4 --grid rule.alpha=1,1.5,2,3,5 \
  --grid communication.rho=0.3,1,3 --grid communication.eta0=1,100 --set communication.b=0.1 \
  --set simulation.plant=ideal --set simulation.duration_s=90 --out "$out/search_cournot" > /dev/null
robots-nash sweep scenarios/coverage.toml --grid rule.alpha=1,1.5,2,3 --grid communication.rho=0.3,1,3 \
  --grid communication.eta0=1,10 --grid communication.b=0.01,0.1 --set simulation.plant=ideal \
  --set simulation.duration_s=80 --out "$out/search_coverage" > /dev/null
# Faults: loss x delay, event-triggered and periodic
for sc in cournot_paper coverage; do
  for scheme in event periodic; do
    robots-nash sweep "scenarios/$sc.toml" --grid faults.loss=0,0.1,0.3,0.5 --grid faults.delay_steps=0,5,20 \
      --set communication.scheme="$scheme" --set communication.period_s=0.1 --set faults.seed=1 \
      --set simulation.plant=ideal --set simulation.duration_s=150 --periodic "" \
      --out "$out/faults_${sc}_$scheme" > /dev/null
  done
done
if [ "${1:-}" = "--bench" ]; then
  robots-nash bench --out "$out/bench" > /dev/null
fi
echo "tables in $out/"
