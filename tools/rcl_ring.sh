#!/bin/bash
# Build tools/rcl_ring.c against the venv's ROS 2 wheels and run it: tools/rcl_ring.sh HOPS SECONDS
# (from the repository root, after `make setup`). The wheels keep their vendored libraries in
# site-packages/*.libs and librcl pulls in the Python message libraries, hence the flags.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$root/.venv
out=${TMPDIR:-/tmp}/hydroexo_rcl_ring
incs=$(for d in "$venv"/include/*; do printf -- "-I%s " "$d"; done)
rpaths=$(for d in "$venv"/lib "$venv"/lib/python3.*/site-packages/*.libs; do printf -- "-Wl,-rpath,%s " "$d"; done)
# shellcheck disable=SC2086
gcc -O2 "$root/tools/rcl_ring.c" -o "$out" $incs -L"$venv/lib" -Wl,--disable-new-dtags $rpaths \
    -Wl,--no-as-needed -lpython3.11 -Wl,--allow-shlib-undefined -lrcl -lrcutils -lrmw -lrosidl_runtime_c \
    -lsensor_msgs__rosidl_typesupport_c -lsensor_msgs__rosidl_generator_c -lm 2> >(grep -v "^/usr/bin/ld: warning" >&2)
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_LOG_DIR=${ROS_LOG_DIR:-${TMPDIR:-/tmp}/hydroexo_rcl_ring_log} "$out" "${1:-7}" "${2:-5}"
