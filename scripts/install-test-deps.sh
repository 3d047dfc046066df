#!/usr/bin/env bash
# install-test-deps.sh: the programs tests/interop.rs runs against horizon's output.
#
#   scripts/install-test-deps.sh          # as root on Debian/Ubuntu; safe to run again
#
# What it installs, only what is missing:
#   hp2xx          (Debian)  renders the HPGL                         -> command hp2xx
#   librsvg2-bin   (Debian)  renders the SVG                          -> command rsvg-convert
#   gnuplot-nox    (Debian)  hidden3d reference for pen-up travel     -> command gnuplot
#   vpype==1.15.0  (PyPI)    reads the SVG and reports paths, length and layers
#                            -> command vpype, a link in /usr/local/bin to a virtualenv
#                               of its own (VPYPE_VENV, default /opt/horizon-vpype), so
#                               its numpy/scipy/shapely never touch the machine's Python
# python3 (used to decode the PNGs with its standard library: zlib) is already on every
# machine; no ImageMagick or Pillow is needed.
#
# Non-interactive (no stdin, DEBIAN_FRONTEND=noninteractive) and idempotent: a second run
# finds everything and does nothing. `apt-get update` runs at most once: only when a
# package has no install candidate (no or stale package lists), or after an install that
# failed on stale lists. Measured here: hp2xx 8 s, the virtualenv 12 s, vpype and its
# wheels (numpy, scipy, shapely: ~60 MB) 28 s, about 60 s in all; gnuplot-nox and
# librsvg2-bin add about 10 s and an `apt-get update` 5-15 s on a fresh machine. With
# everything there it takes about 1 s.
set -euo pipefail

VPYPE_VERSION=1.15.0
VPYPE_VENV=${VPYPE_VENV:-/opt/horizon-vpype}
export DEBIAN_FRONTEND=noninteractive

say() { printf 'install-test-deps: %s\n' "$*" >&2; }
start=$(date +%s)

# ------------------------------------------------------------------ Debian packages
missing=()
command -v hp2xx >/dev/null 2>&1 || missing+=(hp2xx)
command -v rsvg-convert >/dev/null 2>&1 || missing+=(librsvg2-bin)
command -v gnuplot >/dev/null 2>&1 || missing+=(gnuplot-nox)
command -v python3 >/dev/null 2>&1 || missing+=(python3 python3-venv)

if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
        say "missing ${missing[*]}: run this as root on Debian/Ubuntu, or install them"
        exit 1
    fi
    updated=
    update() {
        if [ -z "$updated" ]; then
            say "apt-get update"
            apt-get update -qq </dev/null
            updated=1
        fi
    }
    for p in "${missing[@]}"; do
        # Captured first: `| grep -q` under pipefail fails when apt-cache gets SIGPIPE.
        policy=$(apt-cache policy "$p" 2>/dev/null || true)
        case "$policy" in
            *"Candidate: (none)"* | "") update; break ;;
        esac
    done
    say "apt-get install ${missing[*]}"
    if ! apt-get install -y -qq --no-install-recommends "${missing[@]}" </dev/null >/dev/null; then
        [ -n "$updated" ] && exit 1
        # Stale lists (a version no longer served): refresh once and try again.
        update
        apt-get install -y -qq --no-install-recommends "${missing[@]}" </dev/null >/dev/null
    fi
fi

# ------------------------------------------------------------------ vpype
if ! command -v vpype >/dev/null 2>&1; then
    if [ ! -x "$VPYPE_VENV/bin/vpype" ]; then
        say "vpype $VPYPE_VERSION into $VPYPE_VENV"
        if ! python3 -m venv "$VPYPE_VENV" 2>/dev/null; then
            # Debian's python3 without ensurepip.
            rm -rf "$VPYPE_VENV"
            if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
                apt-get install -y -qq --no-install-recommends python3-venv </dev/null >/dev/null
            fi
            python3 -m venv "$VPYPE_VENV"
        fi
        "$VPYPE_VENV/bin/pip" install -q --disable-pip-version-check --no-input \
            "vpype==$VPYPE_VERSION" </dev/null
    fi
    # On PATH for everyone, CI and cargo test included.
    ln -sf "$VPYPE_VENV/bin/vpype" /usr/local/bin/vpype
fi

# ------------------------------------------------------------------ check
for c in hp2xx rsvg-convert gnuplot vpype python3; do
    command -v "$c" >/dev/null 2>&1 || { say "still missing: $c"; exit 1; }
done
version=$(vpype --version </dev/null 2>&1) || { say "vpype does not run: $version"; exit 1; }
say "ready: hp2xx, rsvg-convert, gnuplot, ${version%%$'\n'*}, python3 ($(($(date +%s) - start)) s)"
