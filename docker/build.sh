#!/usr/bin/env bash
# Builds the static binary and the image `intercept-planner:latest` (or the tag in $1) from it.
set -euo pipefail
cd "$(dirname "$0")/.."
tag="${1:-intercept-planner:latest}"
RUSTFLAGS="-C target-feature=+crt-static" cargo build --profile container \
  --target x86_64-unknown-linux-gnu --bin intercept-planner
mkdir -p docker/context
cp target/x86_64-unknown-linux-gnu/container/intercept-planner docker/context/intercept-planner
docker build -q -t "$tag" -f docker/Dockerfile docker/context
echo "built $tag"
