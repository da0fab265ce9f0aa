#!/usr/bin/env bash
# Container tests: build the image and start three replicas; twice, once with the client
# balancing over the three and once through nginx (grpc_pass, on the host: `nginx` on PATH or
# $NGINX): plan through them, kill a replica with calls and a guidance stream in flight, and
# drain one with SIGTERM under load. Skipped, and said so, where no Docker engine runs.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! docker info >/dev/null 2>&1; then
  echo "container tests SKIPPED: no Docker engine on this machine"
  exit 0
fi
if ! command -v "${NGINX:-nginx}" >/dev/null; then
  echo "container tests need nginx (Debian: apt-get install nginx-light)" >&2
  exit 1
fi
bash docker/build.sh intercept-planner:test
# One at a time: each starts three replicas on the machine's cores.
INTERCEPT_IMAGE=intercept-planner:test cargo test --test containers -- --ignored --nocapture --test-threads=1
