#!/bin/bash
# $1 tree (head|new) $2 case $3 tag
T=/work/wt-$1
mkdir -p /tmp/s17/ab/pc_$1; chmod 700 /tmp/s17/ab/pc_$1
cd $T
PYTHONPATH=$T/src NUMBA_CACHE_DIR=/tmp/s17/nc_$1 PWLSIM_CACHE_DIR=/tmp/s17/ab/pc_$1 python /work/main/benchmarks/speed_modes.py --case $2 --specialise --seconds 8 --processes 1 --json /tmp/s17/ab/b/$2_$1_$3.json > /dev/null 2>>/tmp/s17/ab/err.txt
