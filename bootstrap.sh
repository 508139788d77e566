#!/bin/sh
# Fresh Debian/Ubuntu machine -> working foamfx. Usage: sh bootstrap.sh [make targets]
#   sh bootstrap.sh demo    install everything, simulate + export + render the default scene
#   sh bootstrap.sh test    install everything, run the test suite
# Installs only what is missing (idempotent), as root or through sudo.
set -eu
cd "$(dirname "$0")"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
# python3-openvdb is not on PyPI: the distribution's module (and vdb_print from
# libopenvdb-tools) is used, and the virtual environment sees it through
# --system-site-packages.
PACKAGES="make python3 python3-venv python3-dev python3-numpy python3-openvdb libopenvdb-tools"
missing=""
for p in $PACKAGES; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
    echo "bootstrap: installing Debian packages:$missing"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing
fi
exec make "$@"
