#!/bin/bash
# The emulated brick: Debian's armel CPython (soft-float ARMv5TE) unpacked into a
# cache folder, qemu-user, our instruction-counting TCG plugin, python-ev3dev2
# (and the baseline's filterpy) as pure Python beside it.
#
#   sudo bash benchmarks/emulated_brick/setup.sh [CACHE]      (as root, on Debian 12)
#
# CACHE defaults to $EV3BIKE_EMU_CACHE or ~/.cache/ev3bike/emulated-brick. Nothing
# is installed over the host's Python: the armel packages are fetched with
# `apt-get download` and unpacked with `dpkg -x` into CACHE/root. Idempotent: a
# second run checks and returns in about a second. PYTHON (default: the checkout's
# .venv/bin/python, else python3) is the host interpreter whose site-packages hold
# python-ev3dev2 and filterpy (pip install -e '.[test]').
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
CACHE="${1:-${EV3BIKE_EMU_CACHE:-$HOME/.cache/ev3bike/emulated-brick}}"
REPO="$(dirname "$(dirname "$HERE")")"
if [ -z "${PYTHON:-}" ]; then
    if [ -x "$REPO/.venv/bin/python" ]; then PYTHON="$REPO/.venv/bin/python"; else PYTHON=python3; fi
fi
ROOT="$CACHE/root"
TRIPLET=arm-linux-gnueabi
mkdir -p "$CACHE/debs" "$CACHE/site"

say() { echo "emulated-brick setup: $*"; }

# The armel CPython 3.11 and what its interpreter, stdlib extensions, yaml, numpy
# and scipy link to (checked below: every DT_NEEDED of the tree must resolve in it).
ARMEL_PKGS="libc6 libgcc-s1 libstdc++6 libatomic1 libgfortran5 zlib1g libexpat1 libffi8 libssl3
 libbz2-1.0 liblzma5 libuuid1 libcrypt1 libncursesw6 libtinfo6 libreadline8 libsqlite3-0 libdb5.3
 libnsl2 libtirpc3 libgssapi-krb5-2 libkrb5-3 libk5crypto3 libkrb5support0 libcom-err2 libkeyutils1
 libyaml-0-2
 python3.11-minimal libpython3.11-minimal libpython3.11-stdlib python3-yaml
 python3-numpy libblas3 liblapack3 python3-scipy liblbfgsb0"
ALL_PKGS="python3-decorator"     # architecture "all", for scipy

need_apt=0
command -v qemu-arm >/dev/null || need_apt=1
command -v gcc >/dev/null || need_apt=1
command -v ${TRIPLET}-as >/dev/null || need_apt=1
if ! dpkg --print-foreign-architectures | grep -qx armel; then
    say "dpkg --add-architecture armel"
    dpkg --add-architecture armel
    need_apt=1
fi
if ! apt-cache show python3.11-minimal:armel >/dev/null 2>&1; then need_apt=1; fi
if [ $need_apt = 1 ]; then
    say "apt-get update; apt-get install qemu-user gcc binutils-${TRIPLET}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq qemu-user gcc "binutils-${TRIPLET}" >/dev/null
fi

# 1. The armel packages, downloaded once (a .deb already in CACHE/debs is kept).
cd "$CACHE/debs"
want=""
for p in $ARMEL_PKGS; do ls "${p}"_*_armel.deb >/dev/null 2>&1 || want="$want $p:armel"; done
for p in $ALL_PKGS; do ls "${p}"_*_all.deb >/dev/null 2>&1 || want="$want $p"; done
if [ -n "$want" ]; then
    say "apt-get download$want"
    apt-get download -qq -o APT::Sandbox::User=root $want
fi

# 2. Unpacked into CACHE/root (again only when the set of .debs changed).
stamp="$(ls -1 *.deb | sha256sum | cut -c1-16)"
if [ "$(cat "$ROOT/.stamp" 2>/dev/null)" != "$stamp" ]; then
    say "unpacking $(ls -1 *.deb | wc -l) packages into $ROOT"
    rm -rf "$ROOT"; mkdir -p "$ROOT"
    for d in *.deb; do dpkg -x "$d" "$ROOT"; done
    # What the maintainer scripts would have made: the BLAS/LAPACK alternatives and
    # the python3 name.
    lib="$ROOT/usr/lib/$TRIPLET"
    ln -sf blas/libblas.so.3 "$lib/libblas.so.3"
    ln -sf lapack/liblapack.so.3 "$lib/liblapack.so.3"
    ln -sf python3.11 "$ROOT/usr/bin/python3"
    echo "$stamp" > "$ROOT/.stamp"
fi

# 3. Every shared library the tree's ELF files need is in the tree.
missing="$(find "$ROOT" -type f \( -name '*.so*' -o -path '*/bin/*' \) -not -path '*/gconv/*' -print0 \
    | xargs -0 sh -c 'readelf -d "$@" 2>/dev/null; exit 0' _ | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p' | sort -u \
    | while read -r so; do
        [ -e "$ROOT/lib/$TRIPLET/$so" ] || [ -e "$ROOT/usr/lib/$TRIPLET/$so" ] || [ -e "$ROOT/lib/$so" ] || echo "$so"
      done)"
if [ -n "$missing" ]; then
    say "the armel tree lacks: $(echo $missing)" >&2
    exit 1
fi

# 4. python-ev3dev2 and filterpy as pure Python, copied from the host's site-packages.
for mod in ev3dev2 filterpy; do
    if ! src="$("$PYTHON" -c "import os, $mod; print(os.path.dirname($mod.__file__))" 2>/dev/null)"; then
        say "$PYTHON cannot import $mod: set PYTHON to the venv of pip install -e '.[test]'" >&2
        exit 1
    fi
    if [ ! -d "$CACHE/site/$mod" ] || [ -n "$(diff -rq -x __pycache__ "$src" "$CACHE/site/$mod" 2>&1)" ]; then
        rm -rf "$CACHE/site/$mod"
        cp -r "$src" "$CACHE/site/$mod"
        find "$CACHE/site/$mod" -name __pycache__ -prune -exec rm -rf {} +
    fi
done

# PyYAML alone (pure Python, its C part is ARM) for a host interpreter under qemu-x86_64
# (benchmarks/emulated.py --interpreters compares CPython versions).
mkdir -p "$CACHE/site-yaml"
ln -sfn ../root/usr/lib/python3/dist-packages/yaml "$CACHE/site-yaml/yaml"

# 5. qemu-plugin.h from Debian's source package of the installed qemu (only the header
#    is kept), then our plugin.
QV="$(dpkg-query -W -f '${source:Version}' qemu-user)"
if [ "$(cat "$CACHE/qemu-plugin.h.version" 2>/dev/null)" != "$QV" ]; then
    say "qemu-plugin.h from the qemu $QV source package"
    src_list=/etc/apt/sources.list.d/ev3bike-emulated-src.sources
    # A deb-src entry for the suites and mirror the system already uses.
    sed -e 's/^Types: deb$/Types: deb-src/' /etc/apt/sources.list.d/debian.sources > "$src_list"
    tmp="$(mktemp -d)"
    trap 'rm -rf "$tmp"; rm -f "$src_list"' EXIT
    apt-get update -qq
    (cd "$tmp" && apt-get source --download-only -qq -o APT::Sandbox::User=root "qemu=$QV" >/dev/null)
    orig="$(ls "$tmp"/qemu_*.orig.tar.* | head -1)"
    tar -xf "$orig" -C "$tmp" --wildcards '*/include/qemu/qemu-plugin.h'
    cp "$(find "$tmp" -name qemu-plugin.h | head -1)" "$CACHE/qemu-plugin.h"
    rm -f "$src_list"; apt-get update -qq
    echo "$QV" > "$CACHE/qemu-plugin.h.version"
fi
plugin="$CACHE/libicount.so"
if [ ! -e "$plugin" ] || [ "$HERE/icount.c" -nt "$plugin" ] || [ "$CACHE/qemu-plugin.h" -nt "$plugin" ]; then
    gcc -O2 -Wall -Werror -shared -fPIC -I"$CACHE" -o "$plugin" "$HERE/icount.c"
fi

# 6. The counter checked on a program whose instruction count is known.
if [ ! -e "$CACHE/known.ok" ] || [ "$plugin" -nt "$CACHE/known.ok" ]; then
    "$PYTHON" "$HERE/check_counter.py" --cache "$CACHE"
    touch "$CACHE/known.ok"
fi
# 7. The brick's own PyYAML: ev3dev-stretch takes python3-yaml from Debian stretch, PyYAML 3.12
#    (docs/deploy.md). Its pure-Python part from PyPI's source archive, for
#    tests/onboard/test_brick_pyyaml.py (its C part needs libyaml 0.1.7, which no registry here has).
if [ ! -e "$CACHE/pyyaml-3.12/yaml/__init__.py" ]; then
    ytmp="$(mktemp -d)"
    if "$PYTHON" -m pip download --quiet --no-deps --no-binary :all: --dest "$ytmp" "PyYAML==3.12" \
        && "$PYTHON" -c "import sys, zipfile; zipfile.ZipFile(sys.argv[1]).extractall(sys.argv[2])" \
            "$ytmp/PyYAML-3.12.zip" "$ytmp"; then
        mkdir -p "$CACHE/pyyaml-3.12"
        cp -r "$ytmp/PyYAML-3.12/lib3/yaml" "$CACHE/pyyaml-3.12/yaml"
    else
        say "PyYAML 3.12 could not be fetched; tests/onboard/test_brick_pyyaml.py will skip"
    fi
    rm -rf "$ytmp"
fi
say "ready in $CACHE"
