#!/usr/bin/env bash
# Tune, then validate through the node graph: GA-tune the controller in-process (`rov-dp tune`), run the lockstep
# graph with the untuned and with the tuned gains on the same scenario and seed (both recorded), and compare the
# two bags.
#
#   launch_scripts/tune.sh --out DIR [--controller l1|pid] [--genes kg_x,kg_y,kg_z] [--generations N]
#                          [--population N] [--seed N] [--duration S] [--scenario FILE] [--tune-duration S]
#
# DIR/ afterwards: tuned.yaml (+ tuned.png convergence plot, tune.log), untuned/ and tuned/ (run folders of
# run.sh: bag, params, logs), report/ (rov-dp compare: report.md, figures, summaries.json).
{   # the whole script is parsed before it runs: editing this file cannot derail a run in progress
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)"
ROOT="$(cd "$HERE/.." && pwd -P)"
[[ -d "$ROOT/.venv/bin" ]] && export PATH="$ROOT/.venv/bin:$PATH" && export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$ROOT/.venv}"

controller=l1 genes="" generations=50 population="" seed=0 duration=60 scenario=scenario_paper.yaml out=""
tune_duration=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --controller) controller="$2"; shift 2 ;;
    --genes) genes="$2"; shift 2 ;;
    --generations) generations="$2"; shift 2 ;;
    --population) population="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --tune-duration) tune_duration="$2"; shift 2 ;;
    --scenario) scenario="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "tune.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
[[ -n "$out" ]] || { echo "tune.sh: --out DIR is required" >&2; exit 2; }
[[ -e "$out" && -n "$(ls -A "$out" 2>/dev/null)" ]] && { echo "tune.sh: --out '$out' exists and is not empty" >&2; exit 2; }
mkdir -p "$out"

args=(--controller "$controller" --generations "$generations" --seed "$seed" --scenario "$scenario"
      --out "$out/tuned.yaml")
[[ -n "$genes" ]] && args+=(--genes "$genes")
[[ -n "$population" ]] && args+=(--population "$population")
[[ -n "$tune_duration" ]] && args+=(--duration "$tune_duration")
echo "tune.sh: tuning ($controller) ..."
rov-dp tune "${args[@]}" | tee "$out/tune.log"

run=(--controller "$controller" --mode lockstep --duration "$duration" --seed "$seed" --scenario "$scenario")
echo "tune.sh: validating through the graph: untuned run ..."
"$HERE/run.sh" "${run[@]}" --out "$out/untuned"
echo "tune.sh: validating through the graph: tuned run ..."
"$HERE/run.sh" "${run[@]}" --params-file "controller=$out/tuned.yaml" --out "$out/tuned"
rov-dp compare "$out/untuned" "$out/tuned" --names untuned tuned --out "$out/report"
echo "tune.sh: report in $out/report/report.md"
}
