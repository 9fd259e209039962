#!/usr/bin/env bash
# Issues #13 and #16: the demo's memory recipe with a memory that does not read the probe's own
# motion (DengConfig.history_motion = "none"; the demo's reads its direction). In the 10 Hz loop
# on breathing patients the direction memory copies the way it has been going: 14 of its 31
# free-breathing failures on 50 scans (runs/exp18/breathing_10hz_r5) are starts with the kidney
# out of view that drive 100-340 mm along -x and never see it, which looked like a policy going
# on the way it went. Without the motion input, what moved must be seen in the frame pair.
# Here, on still patients at 2 Hz: the demo's searching demonstrations, memory behaviour cloning
# with history_motion = "none", its DAgger, on the demo's 200 held-out scans and 100 far starts,
# paired against the demo run D's memory + DAgger policy. OUT (runs/exp19/no_motion),
# DAGGER_SEED as memory_recipe.sh. Result (docs/EXPERIMENTS.md): 76.0 % held-out and 51 % far, against the
# demo's policy's 95.5 / 70 %; not adopted.
set -euo pipefail
D=${DEMO_RUN:-runs/demo/default}; E=${OUT:-runs/exp19/no_motion}
. bench/experiments/memory_recipe.sh
memory_recipe "$E" "memory without motion" "$D/logs/demos-seed0-n300-search.mcap" \
  --set "model.history_motion='none'"
