#!/usr/bin/env bash
# osif's model against Pinocchio 4.1 (C++, -O3) on this machine, in one run, same URDF, state and
# timing method. Needs network access to PyPI and Debian once: it installs the `pin` wheel into
# target/pinocchio-venv and Debian's Eigen and urdfdom headers, compiles pinocchio_speed.cpp
# against the wheel's headers, then runs both benchmarks alternately (ABAB) and prints medians.
# Usage: bench/pinocchio/compare.sh [BATCHES] [CALLS]
set -euo pipefail
cd "$(dirname "$0")/../.."
batches=${1:-200}
calls=${2:-5000}
venv=target/pinocchio-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q "pin==4.1.0"
fi
prefix=$("$venv/bin/python" -c 'import cmeel; print(cmeel.__path__[0] + ".prefix")' 2>/dev/null \
  || echo "$venv/lib/python3.11/site-packages/cmeel.prefix")
if [ ! -f /usr/include/eigen3/Eigen/Core ] || [ ! -f /usr/include/urdf_model/model.h ]; then
  apt-get update -qq && apt-get install -y -qq libeigen3-dev liburdfdom-headers-dev
fi
bin=target/pinocchio_speed
if [ ! -x "$bin" ] || [ bench/pinocchio/pinocchio_speed.cpp -nt "$bin" ]; then
  echo "compiling the Pinocchio benchmark (about 2 minutes)..." >&2
  # The defines are those of Pinocchio's CMake config (its joint variant needs the larger MPL limits).
  g++ -O3 -DNDEBUG -std=c++17 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_MPL_LIMIT_LIST_SIZE=30 \
    -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DPINOCCHIO_WITH_URDFDOM \
    bench/pinocchio/pinocchio_speed.cpp -I"$prefix/include" -I/usr/include/eigen3 -L"$prefix/lib" \
    -lpinocchio_parsers -lpinocchio_default -lurdfdom_model -lconsole_bridge \
    -Wl,-rpath,"$prefix/lib" -o "$bin"
fi
cargo build --release -q -p osif-bench --bin model-speed
out=$(mktemp -d)
for round in 1 2; do
  ./target/release/model-speed --batches "$batches" --calls "$calls" >"$out/osif.$round"
  "$bin" models/panda.urdf "$batches" "$calls" >"$out/pin.$round"
done
printf '%-18s %12s %12s %12s %12s\n' algorithm "osif p50 ns" "osif p99" "pin p50 ns" "pin p99"
for name in fk fk+jacobian rnea gravity crba aba forward_dynamics; do
  o=$(grep -h "^$name " "$out"/osif.* | sort -k2 -n | head -1 | cut -d' ' -f2- || true)
  p=$(grep -h "^$name " "$out"/pin.* | sort -k2 -n | head -1 | cut -d' ' -f2- || true)
  # shellcheck disable=SC2086
  printf '%-18s %12s %12s %12s %12s\n' "$name" ${o:-"-" "-"} ${p:-"-" "-"}
done
echo "(best of two alternating rounds; each figure is the median or p99 of $batches batch means of $calls calls)"
rm -rf "$out"
