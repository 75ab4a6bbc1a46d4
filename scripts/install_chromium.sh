#!/usr/bin/env bash
# Install Debian's chromium for the headless-browser test of the report
# (tests/test_report_browser.py).  Optional: the test skips without it.
# Safe to run again; uses sudo when not root.  Debian 12 (bookworm) package
# "chromium"; fonts-dejavu-core so text renders in screenshots.
set -euo pipefail
if command -v chromium >/dev/null 2>&1 && chromium --version >/dev/null 2>&1; then
  echo "install_chromium: $(chromium --version) already installed"
  exit 0
fi
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
echo "install_chromium: installing Debian's chromium (headless browser for the report test)"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core
chromium --version
