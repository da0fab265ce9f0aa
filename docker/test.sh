#!/usr/bin/env bash
# Container tests: build the image, start three replicas, plan through each, fail guidance over
# from a killed replica, and drain one with SIGTERM under load. Skipped, and said so, where no
# Docker engine runs.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! docker info >/dev/null 2>&1; then
  echo "container tests SKIPPED: no Docker engine on this machine"
  exit 0
fi
bash docker/build.sh intercept-planner:test
INTERCEPT_IMAGE=intercept-planner:test cargo test --test containers -- --ignored --nocapture
