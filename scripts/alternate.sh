#!/usr/bin/env bash
# alternate.sh: several horizon binaries on one plot, each in turn, round after round;
# prints the median wall time, user CPU and time of each stage (`--stats`: sample,
# hidden-line removal, write), and the largest peak RSS of each. Taking turns spreads this shared host's slow spells over all of them.
#
#   scripts/alternate.sh ROUNDS "ARGS" BIN...
#   scripts/alternate.sh 10 "sin(x)*cos(z) --grid 1000 -o /tmp/a.svg" /tmp/old target/release/horizon
#
# ARGS are split on spaces (quote nothing inside them); `--stats` is added. Needs GNU
# time (/usr/bin/time) and python3.
set -euo pipefail
[ $# -ge 3 ] || { sed -n '2,9p' "$0"; exit 2; }
rounds=$1
args=$2
shift 2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for _ in $(seq "$rounds"); do
    n=0
    for bin in "$@"; do
        n=$((n + 1))
        # shellcheck disable=SC2086 # ARGS are meant to split
        /usr/bin/time -f 'TIME %e %U %M' "$bin" $args --stats 2>"$work/err" >/dev/null
        stage() { sed -n "s/.*$1 \\([0-9.]*\\) ms.*/\\1/p" "$work/err"; }
        echo "$(stage 'hidden-line removal') $(sed -n 's/^TIME //p' "$work/err")" \
            "$(stage sample) $(stage write)" >>"$work/$n"
    done
done
n=0
for bin in "$@"; do
    n=$((n + 1))
    python3 - "$bin" "$work/$n" <<'PY'
import statistics as st, sys
rows = [l.split() for l in open(sys.argv[2]) if l.strip()]
hlr, wall, user = ([float(r[k]) for r in rows] for k in range(3))
rss = max(int(r[3]) for r in rows) / 1024
sample, write = ([float(r[k]) for r in rows] for k in (4, 5))
print(f"{sys.argv[1]}: wall median {st.median(wall):.3f} s (min {min(wall):.3f}), "
      f"hidden-line removal median {st.median(hlr):.1f} ms ({min(hlr):.1f}-{max(hlr):.1f}), "
      f"sample {st.median(sample):.1f} ms, write {st.median(write):.1f} ms "
      f"(min {min(write):.1f}), user median {st.median(user):.2f} s, peak {rss:.1f} MiB, "
      f"{len(rows)} rounds")
PY
done
