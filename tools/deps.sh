#!/bin/sh
# Install the Debian packages splatd needs to build, test and benchmark.
# As root it runs apt-get itself; otherwise it prints the one line to run.
# Usage: tools/deps.sh [build|test|bench|fuzz]   (test implies build; bench and fuzz imply test)
set -e
want=${1:-build}
pkgs="build-essential pkg-config libevent-dev libnetcdf-dev libhdf5-dev zlib1g-dev libpng-dev libx11-dev libxext-dev libudunits2-dev libturbojpeg0-dev libopenmpi-dev openmpi-bin"
case "$want" in
  # libncarg-data ships the real GCM file with latitude stored north to south
  # that tests/e2e/test_debian_geodata.py reads (tests/data/README.md);
  # libjpeg-turbo-progs: djpeg, the independent JPEG decoder of the tests
  test|bench|fuzz) pkgs="$pkgs clang libcmocka-dev netcdf-bin python3 xvfb xdotool x11-apps imagemagick netcat-openbsd libncarg-data libjpeg-turbo-progs" ;;
esac
case "$want" in
  bench) pkgs="$pkgs libvolpack1-dev python3-vtk9 python3-numpy" ;;
  # libFuzzer (clang -fsanitize=fuzzer) for make fuzz
  fuzz) pkgs="$pkgs libclang-rt-14-dev" ;;
esac
missing=""
for p in $pkgs; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ]; then
  echo "deps: installing$missing"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >/dev/null
  apt-get install -y -qq --no-install-recommends $missing >/dev/null
else
  echo "deps: missing packages; run:"
  echo "  sudo apt-get install -y$missing"
  exit 1
fi
