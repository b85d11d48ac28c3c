#!/usr/bin/env bash
# What the real-viewer test needs, installed once: Debian's chromium (and node/npm) with apt-get when missing,
# and with npm into DIR Foxglove Studio's open-source web package (@foxglove/studio-base 1.48.0, its
# prebuilt app bundle), React 17 it runs on, and playwright-core to drive the browser. Prints DIR/node_modules.
#   tests/viewer/setup.sh DIR
set -euo pipefail
dir="${1:?usage: setup.sh DIR}"
need=()
command -v chromium >/dev/null 2>&1 || need+=(chromium)
command -v npm >/dev/null 2>&1 || need+=(nodejs npm)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  echo "viewer setup: installing Debian packages: ${need[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi
mkdir -p "$dir"
if [ ! -f "$dir/node_modules/@foxglove/studio-base/assets/index.js" ] || [ ! -d "$dir/node_modules/playwright-core" ] \
   || [ ! -f "$dir/node_modules/react-dom/umd/react-dom.production.min.js" ]; then
  [ -f "$dir/package.json" ] || echo '{"private": true}' > "$dir/package.json"
  echo "viewer setup: npm install into $dir" >&2
  npm install --prefix "$dir" --no-audit --no-fund --loglevel=error \
    @foxglove/studio-base@1.48.0 react@17.0.2 react-dom@17.0.2 playwright-core@1.65.2 >&2
fi
echo "$dir/node_modules"
