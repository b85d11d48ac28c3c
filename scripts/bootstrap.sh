#!/usr/bin/env bash
# Creates .venv and installs demonet and every plugin editable, with the Debian
# packages the project needs when they are missing. Idempotent: `make` calls it
# only when a pyproject changed since the last run.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
command -v dot >/dev/null 2>&1 || need_apt+=(graphviz)
command -v ip >/dev/null 2>&1 || need_apt+=(iproute2)
command -v openssl >/dev/null 2>&1 || need_apt+=(openssl)
[ -e /usr/lib/x86_64-linux-gnu/libEGL_mesa.so.0 ] || [ -e /usr/lib/aarch64-linux-gnu/libEGL_mesa.so.0 ] \
  || need_apt+=(libegl1 libegl-mesa0 libgl1-mesa-dri libgles2)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "bootstrap: installing Debian packages: ${need_apt[*]}"
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
fi

[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
pkgs=(-e ".[test]" -e kit)  # the core, its simulation kit, every plugin and example
for d in plugins/*/ examples/*/; do
  [ -f "$d/pyproject.toml" ] && pkgs+=(-e "$d")
done
.venv/bin/python -m pip install -q "${pkgs[@]}" 2>&1 | grep -v "is ignored: it is neither" || true
.venv/bin/python -c "import demonet" 
touch .venv/.installed
echo "bootstrap: .venv ready"
