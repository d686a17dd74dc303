#!/usr/bin/env bash
# Build SCOTS v0.2's example binaries for the side-by-side rows of scripts/bench.py, from a
# SCOTS checkout that YOU provide (nothing of SCOTS is part of symctl; nothing is written
# into this repository or into the checkout).
#
#     scripts/build_scots.sh SCOTS_CHECKOUT OUT_DIR
#     SCOTS_DIR=OUT_DIR python scripts/bench.py
#
# SCOTS_CHECKOUT is a SCOTS v0.2 source tree (the issue's figures: upstream commit c2e5cce),
# header-only, so only src/ and utils/ are needed; it is built with
# `g++ -O3 -std=c++11 -include limits` (`limits` because v0.2's headers use
# std::numeric_limits without including it).  OUT_DIR gets:
#
#   dcdc          examples/dcdc/dcdc.cc as published (eta = 2/4e3 = 0.0005)
#   dcdc_eta F    a copy of it, made in OUT_DIR, with eta = F * 0.0005 read from its one
#                 argument: `dcdc_eta 0.5` is eta/2, `dcdc_eta 0.25` is eta/4 (bench.py's
#                 convention: the factor multiplies eta); without an argument it is `dcdc`
#   vehicle       examples/vehicle/vehicle.cc as published
#
# Each binary writes its .scs files into its working directory and exits with status 1 on
# success (as published); bench.py runs them in a scratch directory.
# CXX overrides the compiler (default g++); CXXFLAGS is appended to the flags above.
set -euo pipefail

if [ "$#" -ne 2 ]; then
    echo "usage: $0 SCOTS_CHECKOUT OUT_DIR" >&2
    exit 2
fi
scots=$(cd "$1" && pwd)
mkdir -p "$2"
out=$(cd "$2" && pwd)
cxx=${CXX:-g++}
flags=(-O3 -std=c++11 -include limits -I"$scots/src" -I"$scots/utils" ${CXXFLAGS:-})

for f in src/scots.hh utils/RungeKutta4.hh examples/dcdc/dcdc.cc examples/vehicle/vehicle.cc; do
    if [ ! -f "$scots/$f" ]; then
        echo "$0: $scots/$f not found: is $scots a SCOTS v0.2 checkout?" >&2
        exit 1
    fi
done

# the issue's figures are for upstream commit c2e5cce; a later tree (the fork's newer vehicle
# example, say) builds and runs but gives other results, which bench.py then flags
LC_ALL=C  # the headers' order in the fingerprint (the glob sorts by the collation)
fingerprint=$(cat "$scots"/src/*.hh "$scots/utils/RungeKutta4.hh" "$scots/examples/dcdc/dcdc.cc" \
    "$scots/examples/vehicle/vehicle.cc" | sha256sum | cut -c1-64)
if [ "$fingerprint" != bc1a22b40a3b6343b9c668c82dd08507bbb2d8d78b0a351e1e651f973718b523 ]; then
    echo "$0: warning: $scots differs from SCOTS v0.2 at c2e5cce in src/, utils/ or the" \
        "two examples; its figures are not the issue's" >&2
fi

# the published grid, read from the source so that the copy below is checked against it
eta_line='state_type eta={{2.0/4e3,2.0/4e3}};'
if ! grep -qF "$eta_line" "$scots/examples/dcdc/dcdc.cc"; then
    echo "$0: examples/dcdc/dcdc.cc has no line '$eta_line' (not SCOTS v0.2's dcdc?)" >&2
    exit 1
fi

echo "building $out/dcdc"
"$cxx" "${flags[@]}" "$scots/examples/dcdc/dcdc.cc" -o "$out/dcdc"

# dcdc_eta: main takes the factor; eta is the published one times the factor
echo "building $out/dcdc_eta"
copy="$out/dcdc_eta.cc"
sed -e 's|^int main() {|#include <cstdlib>\nint main(int argc, char** argv) {\n  const double eta_factor = argc > 1 ? std::atof(argv[1]) : 1.0;\n  if (!(eta_factor > 0)) { std::cerr << "dcdc_eta: the factor must be positive\\n"; return 2; }|' \
    -e "s|$(printf '%s' "$eta_line" | sed 's/[][\.*^$/]/\\&/g')|state_type eta={{eta_factor*2.0/4e3,eta_factor*2.0/4e3}};|" \
    "$scots/examples/dcdc/dcdc.cc" > "$copy"
if ! grep -q 'eta_factor\*2.0/4e3' "$copy" || ! grep -q 'int main(int argc' "$copy"; then
    echo "$0: could not make the eta copy of dcdc.cc ($copy)" >&2
    exit 1
fi
"$cxx" "${flags[@]}" -I"$scots/examples/dcdc" "$copy" -o "$out/dcdc_eta"

echo "building $out/vehicle"
"$cxx" "${flags[@]}" "$scots/examples/vehicle/vehicle.cc" -o "$out/vehicle"

echo "done: SCOTS_DIR=$out python scripts/bench.py"
