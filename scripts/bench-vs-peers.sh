#!/usr/bin/env bash
# bench-vs-peers.sh: horizon against PLplot's plmesh and gnuplot's hidden3d, same
# functions, grids and view, whole-process wall time and peak RSS, one run.
#
#   scripts/bench-vs-peers.sh                      # everything (6-8 minutes on 2 cores)
#   GRIDS="100 400 1000" FUNCS=smooth scripts/bench-vs-peers.sh
#
# What is timed (each as a whole process, one at a time, output to a temporary dir):
#   horizon       horizon 'F' --grid N --view 30,30 -o DIR/h.svg
#   plplot-null   plmesh N F -dev null              (scripts/plmesh.c: compute only)
#   plplot-svg    plmesh N F -dev svg -o DIR/p.svg  (with output)
#   gnuplot       gnuplot: set terminal svg; set hidden3d; set isosamples N; set samples
#                 N; set view 60,330; splot F w l   (only up to GNUPLOT_MAX, with a
#                 timeout: hidden3d is O(N^3))
# The views are the same picture: horizon's azimuth 30, elevation 30 is PLplot's
# alt 30, az 30 and gnuplot's `set view 60,330` (gnuplot's `60,30` is its mirror image;
# see docs/performance.md).
#
# Wall time is the median of RUNS runs (default 3) when the first run takes less than
# CHEAP seconds (default 5), else that single run; it is measured around the process
# with nanosecond clock reads; peak RSS and CPU time (user + system) of the same run come
# from `/usr/bin/time -f '%e %M %U %S'`. A gnuplot run that exceeds its timeout is shown
# as ">T".
#
# Environment knobs (defaults in brackets):
#   GRIDS [100 200 400 1000 2000]   FUNCS [smooth stiff pole]   RUNS [3]   CHEAP [5]
#   GNUPLOT_MAX [400]  GNUPLOT_TIMEOUT [300]  TIMEOUT [300] (horizon and PLplot)
#   PLPLOT_SVG_MAX [2000]  (PLplot's SVG is about 440 MB at 1000^2, gigabytes at 2000^2)
#   NO_INSTALL=1 (never run apt-get)  RESULTS=FILE (also write the raw TSV there)
#   TABLE=FILE (only print the table of a TSV written with RESULTS, and exit)
#
# Installs what is missing (as root, with apt-get): gnuplot-nox, libplplot-dev
# (PLplot with its null and svg drivers), hyperfine, pkg-config, a C compiler, GNU time.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
GRIDS=${GRIDS:-"100 200 400 1000 2000"}
FUNCS=${FUNCS:-"smooth stiff pole"}
RUNS=${RUNS:-3}
CHEAP=${CHEAP:-5}
GNUPLOT_MAX=${GNUPLOT_MAX:-400}
GNUPLOT_TIMEOUT=${GNUPLOT_TIMEOUT:-300}
TIMEOUT=${TIMEOUT:-300}
PLPLOT_SVG_MAX=${PLPLOT_SVG_MAX:-2000}

say() { printf '%s\n' "$*" >&2; }

# print_table TSV: the markdown table of a results file (function, N, tool, wall_s,
# rss_mb, cpu_s).
print_table() {
    awk -F'\t' '
    NR == 1 { next }
    {
        key = $1 SUBSEP $2
        if (!(key in seen)) { seen[key] = 1; order[++k] = key; fn[k] = $1; nn[k] = $2 }
        w[key, $3] = $4; m[key, $3] = $5; c[key, $3] = $6
    }
    function cell(key, t) {
        if (w[key, t] == "" || w[key, t] == "-") return "-"
        if (c[key, t] == "" || c[key, t] == "-") return w[key, t]
        return w[key, t] " (" c[key, t] ")"
    }
    function mem(key, t) { return (m[key, t] == "" || m[key, t] == "-") ? "-" : m[key, t] }
    function ratio(key, t,    a, b, r, ca, cb) {
        a = w[key, t]; b = w[key, "horizon"]
        if (b !~ /^[0-9.]+$/ || b + 0 <= 0) return "-"
        if (a ~ /^>/) { sub(/^>/, "", a); return sprintf(">%.1fx", a / b) }
        if (a !~ /^[0-9.]+$/) return "-"
        r = sprintf("%.2fx", a / b)
        # The same ratio of CPU times, where both are large enough to mean something.
        ca = c[key, t]; cb = c[key, "horizon"]
        if (ca ~ /^[0-9.]+$/ && cb ~ /^[0-9.]+$/ && ca + 0 >= 0.1 && cb + 0 >= 0.1)
            r = r sprintf(" (%.2fx)", ca / cb)
        return r
    }
    END {
        print "| function | N | horizon s | horizon MB | PLplot null s | PLplot null MB | PLplot svg s | PLplot svg MB | gnuplot s | gnuplot MB | PLplot null / horizon | PLplot svg / horizon | gnuplot / horizon |"
        print "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
        for (i = 1; i <= k; i++) {
            key = order[i]
            printf "| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |\n", fn[i], nn[i],
                cell(key, "horizon"), mem(key, "horizon"),
                cell(key, "plplot-null"), mem(key, "plplot-null"),
                cell(key, "plplot-svg"), mem(key, "plplot-svg"),
                cell(key, "gnuplot"), mem(key, "gnuplot"),
                ratio(key, "plplot-null"), ratio(key, "plplot-svg"), ratio(key, "gnuplot")
        }
    }' "$1"
}

if [ -n "${TABLE:-}" ]; then
    print_table "$TABLE"
    exit 0
fi

# ---------------------------------------------------------------- installation
need_pkgs=()
command -v gnuplot >/dev/null || need_pkgs+=(gnuplot-nox)
pkg-config --exists plplot 2>/dev/null || need_pkgs+=(libplplot-dev)
command -v pkg-config >/dev/null || need_pkgs+=(pkg-config)
command -v cc >/dev/null || need_pkgs+=(gcc libc6-dev)
[ -x /usr/bin/time ] || need_pkgs+=(time)
command -v hyperfine >/dev/null || need_pkgs+=(hyperfine)
if [ ${#need_pkgs[@]} -gt 0 ]; then
    if [ -n "${NO_INSTALL:-}" ] || [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
        say "missing: ${need_pkgs[*]} (install them, or run as root on Debian/Ubuntu)"
        exit 1
    fi
    say "installing: ${need_pkgs[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi
plplot_drivers=$(pkg-config --variable=drvdir plplot 2>/dev/null || true)
for d in null svg; do
    if [ -n "$plplot_drivers" ] && [ ! -e "$plplot_drivers/$d.driver_info" ]; then
        say "warning: PLplot driver '$d' not found in $plplot_drivers"
    fi
done

# ---------------------------------------------------------------- builds
WORK=$(mktemp -d "${TMPDIR:-/tmp}/bench-vs-peers.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
say "building horizon (release) in $ROOT"
(cd "$ROOT" && cargo build --release --quiet --bin horizon)
HORIZON="${CARGO_TARGET_DIR:-$ROOT/target}/release/horizon"
# A private copy: a concurrent `cargo build` elsewhere cannot swap it mid-run.
cp "$HORIZON" "$WORK/horizon"
HORIZON="$WORK/horizon"
say "compiling scripts/plmesh.c"
# shellcheck disable=SC2046
cc -O2 -o "$WORK/plmesh" "$ROOT/scripts/plmesh.c" $(pkg-config --cflags --libs plplot) -lm

# ---------------------------------------------------------------- the functions
h_expr() { # horizon syntax, variables x and z
    case $1 in
        smooth) echo 'sin(x)*cos(z)' ;;
        stiff) echo 'tanh(50*x)' ;;
        pole) echo 'sin(1/x)' ;;
        spiky) echo 'sin(20*x)*sin(20*z)' ;;
        noisy) echo 'sin(37*x)*cos(41*z)+0.3*sin(97*x*z)' ;;
        *) say "unknown function $1"; exit 2 ;;
    esac
}
g_expr() { # gnuplot syntax, variables x and y
    case $1 in
        smooth) echo 'sin(x)*cos(y)' ;;
        stiff) echo 'tanh(50*x)' ;;
        pole) echo 'sin(1/x)' ;;
        spiky) echo 'sin(20*x)*sin(20*y)' ;;
        noisy) echo 'sin(37*x)*cos(41*y)+0.3*sin(97*x*y)' ;;
    esac
}

# ---------------------------------------------------------------- timing
# run_once TIMEOUT CMD...: prints "WALL_S RSS_MB CPU_S" (CPU: user + system), or
# "timeout RSS_MB -" / "fail - -".
run_once() {
    local limit=$1
    shift
    local t0 t1 rc=0
    t0=$(date +%s%N)
    /usr/bin/time -f '%e %M %U %S' -o "$WORK/time.txt" timeout "$limit" "$@" \
        >"$WORK/stdout.txt" 2>"$WORK/stderr.txt" || rc=$?
    t1=$(date +%s%N)
    local rss_mb cpu_s
    rss_mb=$(tail -n 1 "$WORK/time.txt" | awk '{ printf "%.1f", $2 / 1024 }')
    cpu_s=$(tail -n 1 "$WORK/time.txt" | awk '{ printf "%.2f", $3 + $4 }')
    rm -f "$WORK"/*.svg
    if [ "$rc" = 124 ]; then
        echo "timeout $rss_mb -"
    elif [ "$rc" != 0 ]; then
        say "  failed (exit $rc): $* -- $(head -c 300 "$WORK/stderr.txt")"
        echo "fail - -"
    else
        awk -v a="$t0" -v b="$t1" -v m="$rss_mb" -v c="$cpu_s" \
            'BEGIN { printf "%.3f %s %s\n", (b - a) / 1e9, m, c }'
    fi
}

# measure TIMEOUT CMD...: the run of median wall time among RUNS runs if the first is
# cheap, else the first; prints what run_once prints.
measure() {
    local limit=$1
    shift
    local first
    first=$(run_once "$limit" "$@")
    local w=${first%% *}
    if [ "$w" = timeout ] || [ "$w" = fail ]; then
        echo "$first"
        return
    fi
    if awk -v w="$w" -v c="$CHEAP" 'BEGIN { exit !(w >= c) }' || [ "$RUNS" -le 1 ]; then
        echo "$first"
        return
    fi
    local all=("$first") i
    for ((i = 1; i < RUNS; i++)); do
        all+=("$(run_once "$limit" "$@")")
    done
    printf '%s\n' "${all[@]}" | grep -v -e '^timeout' -e '^fail' | sort -n -k1,1 |
        awk '{ l[NR] = $0 } END { print l[int((NR + 1) / 2)] }'
}

gnuplot_script() { # N FUNCTION OUT
    cat <<EOF
set terminal svg size 800,600
set output '$3'
set xrange [-3:3]
set yrange [-3:3]
unset key
unset tics
unset border
set hidden3d
set isosamples $1
set samples $1
set view 60,330
splot $(g_expr "$2") w l
EOF
}

# ---------------------------------------------------------------- the runs
cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
commit=$(cd "$ROOT" && git rev-parse --short HEAD 2>/dev/null || echo unknown)
dirty=$(cd "$ROOT" && git status --porcelain --untracked-files=no 2>/dev/null | wc -l)
say "machine: $(nproc) cores, $cpu; horizon commit $commit ($dirty modified tracked files)"
say "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
start=$(date +%s)

RAW="$WORK/results.tsv"
printf 'function\tN\ttool\twall_s\trss_mb\tcpu_s\n' >"$RAW"
record() { # FUNCTION N TOOL "WALL RSS CPU"
    local w m c
    read -r w m c <<<"$4"
    printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "$w" "$m" "$c" >>"$RAW"
}

for f in $FUNCS; do
    for n in $GRIDS; do
        say "== $f $n"
        r=$(measure "$TIMEOUT" "$HORIZON" "$(h_expr "$f")" --grid "$n" --view 30,30 -o "$WORK/h.svg")
        say "  horizon      $r"
        record "$f" "$n" horizon "$r"
        r=$(measure "$TIMEOUT" "$WORK/plmesh" "$n" "$f" -dev null)
        say "  plplot-null  $r"
        record "$f" "$n" plplot-null "$r"
        if [ "$n" -le "$PLPLOT_SVG_MAX" ]; then
            r=$(measure "$TIMEOUT" "$WORK/plmesh" "$n" "$f" -dev svg -o "$WORK/p.svg")
        else
            r="- - -"
        fi
        say "  plplot-svg   $r"
        record "$f" "$n" plplot-svg "$r"
        if [ "$n" -le "$GNUPLOT_MAX" ]; then
            gnuplot_script "$n" "$f" "$WORK/g.svg" >"$WORK/g.gp"
            r=$(measure "$GNUPLOT_TIMEOUT" gnuplot "$WORK/g.gp")
            [ "${r%% *}" = timeout ] && r=">$GNUPLOT_TIMEOUT ${r#* }"
        else
            r="- - -"
        fi
        say "  gnuplot      $r"
        record "$f" "$n" gnuplot "$r"
    done
done

# The headline: 1000^2 sin(x)*cos(z) to SVG, with hyperfine if it is there.
if command -v hyperfine >/dev/null; then
    say "== hyperfine: horizon 'sin(x)*cos(z)' --grid 1000 --view 30,30"
    hyperfine --warmup 1 --runs 10 --export-json "$WORK/hf.json" --style basic \
        "$HORIZON 'sin(x)*cos(z)' --grid 1000 --view 30,30 -o $WORK/h.svg" >&2 || true
fi

# ---------------------------------------------------------------- the table
elapsed=$(($(date +%s) - start))
echo
echo "horizon $commit on $(nproc) x $cpu; load average at end $(cut -d' ' -f1-3 /proc/loadavg); ${elapsed} s"
echo
print_table "$RAW"
echo
echo "Times: whole-process wall seconds (median of $RUNS where a run takes under $CHEAP s), with"
echo "user + system CPU seconds of that run in brackets; memory: peak RSS in MiB. Ratios are of"
echo "wall times, peer / horizon (above 1: horizon is faster), with the ratio of CPU times in"
echo "brackets where both are at least 0.1 s: on a machine shared with other work, wall time"
echo "also counts time the cores spent on other processes."
if [ -f "$WORK/hf.json" ] && command -v python3 >/dev/null; then
    python3 - "$WORK/hf.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))["results"][0]
print("hyperfine, horizon sin(x)*cos(z) 1000^2 to SVG, %d runs: mean %.3f s +- %.3f,"
      " median %.3f s, min %.3f s" % (len(r["times"]), r["mean"], r["stddev"],
                                       r["median"], r["min"]))
PY
fi
if [ -n "${RESULTS:-}" ]; then
    cp "$RAW" "$RESULTS"
fi
