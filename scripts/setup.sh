#!/usr/bin/env bash
# One-time, re-runnable set-up for demokit on Debian 12/13 (root or sudo):
#   system packages (Vulkan loader, Mesa lavapipe >= 24.3, FFmpeg shared libraries) and the .venv.
# Prints each step; stops with one clear line when a step cannot be done.
set -euo pipefail
cd "$(dirname "$0")/.."

say()  { printf '[setup] %s\n' "$*"; }
fail() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

if [ "$(id -u)" -eq 0 ]; then SUDO=""; elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then SUDO="sudo -n"; else SUDO="none"; fi

need_pkgs=(libvulkan1 mesa-vulkan-drivers vulkan-tools libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libavdevice-dev libavfilter-dev ffmpeg)
mesa_ok() {
  local v
  v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)
  [ -n "$v" ] && dpkg --compare-versions "$v" ge 24.3
}
pkgs_ok() {
  for p in "${need_pkgs[@]}"; do dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || return 1; done
  mesa_ok
}

if [ "${DEMOKIT_SKIP_SYSTEM:-0}" = "1" ]; then
  say "DEMOKIT_SKIP_SYSTEM=1: not touching system packages"
elif pkgs_ok; then
  say "system packages present (Vulkan loader, Mesa $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers), FFmpeg)"
else
  [ "$SUDO" = "none" ] && fail "system packages missing (${need_pkgs[*]}) and neither root nor passwordless sudo is available; install them by hand or set DEMOKIT_SKIP_SYSTEM=1"
  [ -f /etc/debian_version ] || fail "not a Debian system: install a Vulkan loader, Mesa >= 24.3 lavapipe and FFmpeg shared libraries by hand, then set DEMOKIT_SKIP_SYSTEM=1"
  deb_major=$(cut -d. -f1 /etc/debian_version)
  export DEBIAN_FRONTEND=noninteractive
  if [ "$deb_major" = "12" ] || grep -q bookworm /etc/debian_version; then
    say "Debian 12: enabling bookworm-backports for Mesa >= 24.3 (lavapipe Vulkan for SAPIEN)"
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
      printf 'Types: deb\nURIs: http://deb.debian.org/debian\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' \
        | $SUDO tee /etc/apt/sources.list.d/demokit-backports.sources >/dev/null
    fi
    $SUDO apt-get update -q || fail "apt-get update failed: no Debian registry reachable"
    $SUDO apt-get install -y -q -t bookworm-backports mesa-vulkan-drivers libegl-mesa0 libgl1-mesa-dri libglx-mesa0 \
      || fail "could not install mesa-vulkan-drivers from bookworm-backports"
  else
    say "Debian $deb_major: using its own Mesa"
    $SUDO apt-get update -q || fail "apt-get update failed: no Debian registry reachable"
  fi
  $SUDO apt-get install -y -q "${need_pkgs[@]}" || fail "apt-get install ${need_pkgs[*]} failed"
  mesa_ok || fail "Mesa $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers) is older than 24.3: SAPIEN cannot render on lavapipe"
  say "system packages installed"
fi

[ "${DEMOKIT_SKIP_VENV:-0}" = "1" ] && { say "DEMOKIT_SKIP_VENV=1: not touching .venv"; exit 0; }
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
"$PY" -c 'import sys; assert sys.version_info[:2]==(3,11)' 2>/dev/null || fail "Python 3.11 is required (found $("$PY" --version 2>&1))"
if [ ! -x .venv/bin/python ]; then
  say "creating .venv with $("$PY" --version)"
  "$PY" -m venv .venv || fail "python -m venv failed"
fi
stamp=.venv/.demokit-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  say "installing demokit, its pinned dependencies and the ray extra into .venv (first time: several GB, pip's cache is kept)"
  # (pip's notes about this machine's local wheel folders are noise: filter them, keep real errors)
  set +o pipefail
  .venv/bin/pip install -q -e '.[dev,ray]' 2>&1 | grep -v "Location 'file:" ; rc=${PIPESTATUS[0]}
  set -o pipefail
  [ "$rc" -eq 0 ] || fail "pip install failed (exit $rc): is PyPI reachable?"
  touch "$stamp"
else
  say ".venv up to date"
fi
