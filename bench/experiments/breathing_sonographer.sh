#!/usr/bin/env bash
# Issue #16: the simulated sonographer on breathing patients, 100 held-out scans per row.
#   free / hold: the noise-free stateful hand (the `searching` teacher: reaction lag 0.2 s,
#     extrapolation, feed-forward tracking) in its own 10 Hz loop, 30 s scans, under free
#     breathing (success: >= 80 % of the last breath acceptable) and the breath-hold protocol
#     (success: 1 s of acceptable plane inside a hold).
#   free_2hz: the stateless ideal hand (no lag, no tracking) through the policies' 2 Hz loop,
#     the demo's breathing row, under the same free-breathing definition.
# Measured 2026-12-17 (phantoms 1000-1099, 10 mm / 4 s): free 100 % [96.3-100], median
# tracking RMS over the last breath 2.7 mm; hold 100 % [96.3-100] (RMS over the held steps
# 4.8 mm, approach included; median final distance 0.8 mm); free_2hz 0 % [0-3.7], every scan
# "found it, passed it", RMS 7.5 mm: at 2 Hz the per-image action moves 1.6 mm/s.
set -euo pipefail
E=${OUT:-runs/breathing}
X=bench/experiments
TR=.venv/bin/us-train
Q=${QUALITY:-runs/exp/base/q/best}
N=${SCANS:-100}
mkdir -p "$E"
$TR eval --policy searching= --quality "$Q" --scans "$N" --max-steps 300 \
  --sim-config configs/demo/sim_hand_breathing.toml --out "$E/free"
$TR eval --policy searching= --quality "$Q" --scans "$N" --max-steps 300 \
  --sim-config configs/demo/sim_hand_breath_hold.toml --out "$E/hold"
$TR eval --policy sonographer= --quality "$Q" --scans "$N" --max-steps 60 \
  --sim-config configs/demo/sim_breathing.toml --out "$E/free_2hz"
