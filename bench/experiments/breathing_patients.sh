#!/usr/bin/env bash
# Issue #16, patients who differ: breathing_200.sh with each phantom's breath drawn from
# 5-15 mm and 3-5 s (PATIENTS=1; see there). Results: see docs/EXPERIMENTS.md.
set -euo pipefail
PATIENTS=1 exec bench/experiments/breathing_200.sh
