#!/usr/bin/env bash
# Builds the libFuzzer harnesses (tests/fuzz; docs/fuzzing.md) with clang-14 under ASan + UBSan in
# build-fuzz/ (DQ_FUZZ=ON: the libraries and the harnesses only) and runs each for N seconds over
# a scratch copy of its committed corpus. Fails if any harness finds a crash, a sanitizer report,
# a leak, a timeout or an out-of-memory; the input is left in build-fuzz/findings/<name>/.
#
# Usage: scripts/fuzz.sh [--seconds N] [--jobs J] [--merge] [--list] [NAME...]
#   --seconds N  run each harness N seconds (default 60)
#   --jobs J     build with J parallel jobs (default 2); harnesses always run one at a time
#   --merge      merge the new inputs that add coverage back into tests/fuzz/corpus/<name>/
#                (otherwise the committed corpus is never written)
#   --list       print the harness names and exit
#   NAME...      the harnesses to run (default: all)
# Environment: DQ_FUZZ_BUILD_DIR (default build-fuzz), CXX/CC (default clang++-14/clang-14),
#   DQ_FUZZ_ARGS (extra libFuzzer flags, e.g. "-max_len=8192").
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

ALL=(episode safetensors npy pickle yaml rig protocol task xr glove modbus)
seconds=60
jobs=2
merge=0
names=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --merge) merge=1; shift ;;
    --list) printf '%s\n' "${ALL[@]}"; exit 0 ;;
    -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
    -*) echo "fuzz.sh: unknown option $1" >&2; exit 2 ;;
    *) names+=("$1"); shift ;;
  esac
done
[ ${#names[@]} -gt 0 ] || names=("${ALL[@]}")
for n in "${names[@]}"; do
  [[ " ${ALL[*]} " == *" $n "* ]] || { echo "fuzz.sh: no harness '$n' (have: ${ALL[*]})" >&2; exit 2; }
done

build=$(realpath -m "${DQ_FUZZ_BUILD_DIR:-build-fuzz}")
cxx="${CXX:-clang++-14}"
cc="${CC:-clang-14}"
command -v "$cxx" > /dev/null || { echo "fuzz.sh: $cxx not found (scripts/install-deps.sh installs clang-14)" >&2; exit 1; }

# Libraries: instrumented for coverage (fuzzer-no-link) and checked (ASan, UBSan, libstdc++'s
# bounds assertions); asserts stay on (no NDEBUG). The harnesses add -fsanitize=fuzzer.
san="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
flags="$san -g -O1 -D_GLIBCXX_ASSERTIONS"
t0=$(date +%s)
mkdir -p "$build"
cmake -S . -B "$build" -G Ninja -DDQ_FUZZ=ON -DDQ_BUILD_TESTS=OFF -DDQ_BUILD_BENCH=OFF \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_C_COMPILER="$cc" \
  -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_C_FLAGS="$flags" \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="" -DCMAKE_C_FLAGS_RELWITHDEBINFO="" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" > "$build/configure.log" 2>&1 \
  || { cat "$build/configure.log" >&2; exit 1; }
targets=()
for n in "${names[@]}"; do targets+=("fuzz_$n"); done
nice -n 10 cmake --build "$build" --target "${targets[@]}" -j "$jobs"
t1=$(date +%s)
echo "fuzz.sh: built ${#targets[@]} harnesses in $((t1 - t0)) s"

export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:allocator_may_return_null=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
failed=()
for n in "${names[@]}"; do
  work="$build/work/$n"
  findings="$build/findings/$n"
  rm -rf "$work"
  mkdir -p "$work/corpus" "$findings"
  cp -r "$root/tests/fuzz/corpus/$n/." "$work/corpus/"
  log="$build/work/$n.log"
  echo "fuzz.sh: $n for $seconds s"
  # -rss_limit_mb: an input making a parser allocate past 2 GB is a finding (unbounded allocation);
  # -timeout: one input taking over 10 s is one (a hang).
  if (cd "$work" && TMPDIR="$work" nice -n 19 "$build/tests/fuzz/fuzz_$n" corpus \
        -max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -max_len=16384 \
        -print_final_stats=1 -artifact_prefix="$findings/" ${DQ_FUZZ_ARGS:-}) > "$log" 2>&1; then
    stats=$(grep -E "^#[0-9]+.*(DONE|pulse|NEW|REDUCE|INITED)" "$log" | tail -1)
    echo "fuzz.sh: $n ok: ${stats}"
    if [ "$merge" = 1 ]; then
      "$build/tests/fuzz/fuzz_$n" -merge=1 "$root/tests/fuzz/corpus/$n" "$work/corpus" >> "$log" 2>&1
      echo "fuzz.sh: $n: merged into tests/fuzz/corpus/$n ($(ls "$root/tests/fuzz/corpus/$n" | wc -l) files)"
    fi
  else
    echo "fuzz.sh: $n FAILED (log: $log; input in $findings/):" >&2
    grep -E "ERROR|SUMMARY|fuzz property|terminate|==[0-9]+==" "$log" | head -20 >&2 || tail -30 "$log" >&2
    failed+=("$n")
  fi
done
echo "fuzz.sh: total $(( $(date +%s) - t0 )) s"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: findings in: ${failed[*]}" >&2
  exit 1
fi
