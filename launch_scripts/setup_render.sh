#!/usr/bin/env bash
# Idempotent set-up for `l04 render` (headless frames) and `fake_hw --viewer`: the GL
# libraries MuJoCo's renderer loads at run time. Headless rendering uses EGL on Mesa
# (llvmpipe when there is no GPU); Debian packages only, through apt.
set -euo pipefail
packages=(libegl1 libegl-mesa0 libgl1-mesa-dri libgl1)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if (( ${#missing[@]} )); then
    echo "setup_render: installing ${missing[*]}" >&2
    if [[ $(id -u) == 0 ]]; then sudo=(); else sudo=(sudo); fi
    "${sudo[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
echo "setup_render: EGL and Mesa ready (${packages[*]})" >&2
