#!/usr/bin/env bash
# The CI step of the area comparison (hw/AREA.md): conv_factored with RANK > 1 and the
# Förstner locator's streamed sums (forstner_sums) co-simulated bit-exact against
# harrier-sim's model, and the quick area run (N = 5, 7) asserting that
# the factored designs are smaller than the naive ones where the paper says so.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
"$here/../study/tb/lowrank/run.sh"
"$here/../study/tb/forstner/run.sh"
"$here/area.sh" --quick
