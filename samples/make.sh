#!/usr/bin/env bash
# Regenerates every sample SVG from its command. Run from anywhere: bash samples/make.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
h=./target/release/horizon
run() { local out=$1; shift; echo "horizon $* -o samples/$out"; "$h" "$@" -o "samples/$out"; }
run wave.svg 'sin(x)*cos(z)' --grid 40 --view 30,30 --page 297x210
run bump.svg 'exp(-(x^2+z^2))' --x-range -2:2 --z-range -2:2 --grid 50 --view 40,25 --page 297x210
run sinc.svg 'y = sin(sqrt(x^2+z^2)*3)/(sqrt(x^2+z^2)*3+0.0001)' --x-range -4:4 --z-range -4:4 --grid 60x60 --view 20,35 --page 297x210 --height 0.35
run ridges.svg 'sin(2*x)*exp(-z^2/4)' --lines x --grid 60 --view 10,20 --page 297x210
run saddle-below.svg 'x*z' --x-range -1:1 --z-range -1:1 --grid 24 --view 35,-25 --page 297x210
run bump-hidden.svg 'exp(-(x^2+z^2))' --x-range -2:2 --z-range -2:2 --grid 30 --hidden dashed --page A4 --landscape
run edge-on.svg 'cos(x)*cos(z)' --grid 30 --view 0,15 --page 297x210
