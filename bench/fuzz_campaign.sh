#!/usr/bin/env bash
# The long fuzz campaign: the CI fuzz suite (tests/fuzz) with every example count multiplied
# by SCALE (default 20, about 50,000 inputs), derandomised so a finding can be replayed, under
# the suite's 8 GiB address-space cap.  Prints Hypothesis' statistics per entry point.
#   bash bench/fuzz_campaign.sh [SCALE]
set -euo pipefail
cd "$(dirname "$0")/.."
IMFURN_FUZZ_SCALE="${1:-20}" exec python -m pytest tests/fuzz -q -p no:cacheprovider \
    --hypothesis-show-statistics
