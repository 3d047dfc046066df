#!/usr/bin/env bash
# byte-cases.sh: the cases whose output bytes a change that should keep them is held to.
#
#   scripts/byte-cases.sh BIN OUTDIR
#   scripts/byte-cases.sh /tmp/horizon-old /tmp/old; scripts/byte-cases.sh target/release/horizon /tmp/new
#   diff -r /tmp/old /tmp/new && echo same
#
# Writes each case's output (N.out) and standard error with its exit code (N.err) under
# OUTDIR: 480 small cases (8 surfaces, grids 7, 40 and 150x90, views 30,30, -20,60,
# 120,-25 and 0,89, five option sets), 120 cases cut into stripes for the hidden-line
# stage (cut-N: 6 surfaces, 5 views, 4 option sets at grids 300-500), and two large
# plots (sin(x)*cos(z) at 1000^2 to SVG, the spiky surface at 600^2 to HPGL). About
# five minutes on 2 cores.
set -euo pipefail
[ $# -eq 2 ] || { sed -n '2,13p' "$0"; exit 2; }
bin=$1
out=$2
mkdir -p "$out"
i=0
for f in 'sin(x)*cos(z)' 'sin(20*x)*sin(20*z)' 'tanh(50*x)' 'sin(1/x)*z' '1/(x^2+z^2-1)' \
    'sqrt(4-x^2-z^2)' 'floor(x)*z' 'exp(-(x^2+z^2))*10'; do
    for g in 7 40 150x90; do
        for v in 30,30 -20,60 120,-25 0,89; do
            for extra in "" "--lines x" "--lines z --occlusion lines" "--hidden dashed -f hpgl" \
                "-f json --samples 30"; do
                i=$((i + 1))
                # shellcheck disable=SC2086 # the option sets are meant to split
                rc=0; "$bin" "$f" --grid "$g" --view "$v" $extra >"$out/$i.out" 2>"$out/$i.err" || rc=$?
                echo "rc $rc" >>"$out/$i.err"
            done
        done
    done
done
c=0
for f in 'sin(x)*cos(z)' 'sin(20*x)*sin(20*z)' 'tanh(50*x)' 'sqrt(4-x^2-z^2)' 'floor(x)*z' \
    '1/(x^2+z^2-1)'; do
    for v in 30,30 -20,60 120,-25 45,10 0,89; do
        for extra in "--grid 400" "--grid 500x300 --lines x" "--grid 350 --hidden dashed -f hpgl" \
            "--grid 300 -f json --lines z"; do
            c=$((c + 1))
            # shellcheck disable=SC2086
            rc=0; "$bin" "$f" --view "$v" $extra >"$out/cut-$c.out" 2>"$out/cut-$c.err" || rc=$?
            echo "rc $rc" >>"$out/cut-$c.err"
        done
    done
done
"$bin" 'sin(x)*cos(z)' --grid 1000 >"$out/big.svg"
"$bin" 'sin(20*x)*sin(20*z)' --grid 600 -f hpgl >"$out/big.hpgl"
echo "$i small, $c cut and 2 large cases in $out"
