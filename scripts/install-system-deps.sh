#!/usr/bin/env bash
# Debian packages the test suite needs: PostgreSQL (database tests run on it as well as SQLite)
# and Chromium with its driver (browser tests drive /usr/bin/chromium through Playwright; no
# browser is ever downloaded), and a CJK font for the analysis figures. Installs only what is
# missing.
set -euo pipefail

missing=()
ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1 || missing+=(postgresql)
[ -x /usr/bin/chromium ] || missing+=(chromium)
[ -x /usr/bin/chromedriver ] || missing+=(chromium-driver)
# A CJK font for figures of measures named in Japanese, Chinese or Korean (analysis/plots.py).
ls /usr/share/fonts/opentype/noto/NotoSansCJK-Regular.ttc >/dev/null 2>&1 || missing+=(fonts-noto-cjk)

if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "install-system-deps: need root to apt-get install ${missing[*]}" >&2
        exit 1
    fi
    echo "install-system-deps: apt-get install ${missing[*]}" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}"
fi
