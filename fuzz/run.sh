#!/usr/bin/env bash
# Runs every fuzz target for a bounded time from its committed corpus (CI: 60 s each).
#   bash fuzz/run.sh            # FUZZ_SECONDS=600 bash fuzz/run.sh for a longer run
# Stable Rust: libFuzzer's coverage instrumentation without a sanitizer (`-s none`); a nightly
# toolchain can add AddressSanitizer with `cargo +nightly fuzz run <target>`.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${FUZZ_SECONDS:-60}"
for target in plan_request guidance_session; do
  echo "-- $target, ${seconds} s"
  log="$(mktemp)"
  status=0
  cargo fuzz run -s none --release "$target" -- \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 >"$log" 2>&1 ||
    status=$?
  # libFuzzer's progress lines stay in the log; its summary and any finding are shown.
  grep -E "^(stat::number_of_executed_units|stat::new_units_added|Done)|panicked|ERROR|SUMMARY|Failing input|artifact_prefix=|Test unit" "$log" || true
  rm -f "$log"
  if [ "$status" -ne 0 ]; then
    echo "fuzz target $target failed (exit $status); the input is under fuzz/artifacts/$target/"
    exit "$status"
  fi
done
