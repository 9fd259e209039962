#!/usr/bin/env bash
# Issue #13: the translation executed at K = 2 samples' worth, the rotation at one sample's
# (DengConfig.rotation_execution_scale = 1). Under the demo's DAgger the policy's orientation
# drifts round by round (median final angle 1.5 deg after round 1, 3.0 deg after round 5; the
# teacher's dox / doy labels reach 30 times the demonstrations' second moment,
# label_moments.py), and at K = 2 every step's rotation error counts twice. From the demo's
# memory behaviour cloning (the same weights, the rotation scale set in its config), with
# dagger_rotation_weights.sh's dO-weighted DAgger, for each DAgger seed of SEEDS (default
# "0"); paired against dagger_rotation_weights.sh's policy of the same seed. Results: see the
# docs/EXPERIMENTS.md.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp13/rotation_scale}; TR=.venv/bin/us-train
PY=.venv/bin/python; SEEDS=${SEEDS:-0}
W=${WEIGHTED:-runs/exp13/dagger_rotation_weights}
mkdir -p "$E/memory_bc"
cp "$D/memory_bc/best/model.safetensors" "$E/memory_bc/"
$PY -c 'import json, sys; m = json.load(open(sys.argv[1])); m["model"]["rotation_execution_scale"] = 1.0; json.dump(m, open(sys.argv[2], "w"), indent=2)' \
  "$D/memory_bc/best/config.json" "$E/memory_bc/config.json"
extra_pairs() { pair_if_present "$W/eval/eval.json" "dO 0.2 s$1" "$1"; }
. bench/experiments/dagger_variant.sh
dagger_variant "$E" "rotation x1" --set "action_loss_weights=[1.0, 1.0, 1.0, 0.2, 0.2, 0.2, 0.2]" \
  --set "policy_checkpoint='$E/memory_bc'"
