#!/usr/bin/env bash
# Sets a Debian or Ubuntu machine up for pepper-kit, idempotently: the Debian packages of
# tests/apt-packages.txt, and a project-local Python venv (.venv) with the wheels of
# tests/requirements.txt (ONNX Runtime, whose libonnxruntime.so pepper-kit loads at run time, and
# catkin_lint for the message packages, cargo-zigbuild and zig for the robot's binary); the
# Rust target aarch64-unknown-linux-gnu; and ONNX Runtime's aarch64 library in target/aarch64-ort
# (from PyPI's manylinux aarch64 wheel, checked against tests/onnxruntime-aarch64.sha256) for the
# robot binary's smoke test under qemu (tests/it/aarch64.rs).
# Needs a Rust toolchain (rustup) already; uses sudo when not run as root.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null 2>&1; then
    echo "error: cargo not found: install Rust first (rustup, https://rustup.rs)" >&2
    exit 2
fi

# Disk space first: a fresh build and test run takes about 8 GiB (target/debug 6, target/release
# 1.5, .venv 0.6); a full disk would otherwise fail deep inside a C++ build script with no word
# of why. What target/ already holds counts towards it.
target_dir=${CARGO_TARGET_DIR:-target}
mkdir -p "$target_dir"
need_kib=$((8 * 1024 * 1024 - $(du -sk "$target_dir" | cut -f1)))
[ "$need_kib" -lt $((1024 * 1024)) ] && need_kib=$((1024 * 1024))
free_kib=$(df -Pk "$target_dir" | awk 'NR == 2 { print $4 }')
if [ "$free_kib" -lt "$need_kib" ]; then
    echo "error: only $((free_kib / 1024)) MiB free on the file system of $target_dir;" \
        "building and testing pepper-kit needs about $((need_kib / 1024)) MiB more there." \
        "Free some space (old clones and their target/ directories) and run this again." >&2
    exit 4
fi

missing=()
while read -r pkg; do
    [ -z "$pkg" ] && continue
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done < <(grep -v '^\s*#' tests/apt-packages.txt)
if [ "${#missing[@]}" -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "setup: installing ${missing[*]}" >&2
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt

if command -v rustup >/dev/null 2>&1 && ! rustup target list --installed | grep -qx aarch64-unknown-linux-gnu; then
    rustup target add aarch64-unknown-linux-gnu
fi

# ONNX Runtime for aarch64: the wheel is only unpacked (it is not this machine's), its SHA-256
# checked first.
ort_dir=target/aarch64-ort
read -r ort_sha ort_wheel < tests/onnxruntime-aarch64.sha256
ort_version=$(echo "$ort_wheel" | cut -d- -f2)
if [ ! -f "$ort_dir/libonnxruntime.so.$ort_version" ]; then
    mkdir -p "$ort_dir"
    if [ ! -f "$ort_dir/$ort_wheel" ]; then
        .venv/bin/python -m pip download --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
            --platform manylinux_2_28_aarch64 --python-version 3.11 -d "$ort_dir" "onnxruntime==$ort_version"
    fi
    if ! echo "$ort_sha  $ort_dir/$ort_wheel" | sha256sum --check --quiet; then
        echo "error: $ort_dir/$ort_wheel does not have the SHA-256 of tests/onnxruntime-aarch64.sha256" >&2
        rm -f "$ort_dir/$ort_wheel"
        exit 3
    fi
    tmp=$(mktemp -d "$ort_dir/unpack.XXXXXX")
    .venv/bin/python -m zipfile -e "$ort_dir/$ort_wheel" "$tmp"
    mv "$tmp/onnxruntime/capi/libonnxruntime.so.$ort_version" "$ort_dir/"
    rm -rf "$tmp" "$ort_dir/$ort_wheel"
fi
echo "setup: ready (ONNX Runtime in .venv, for aarch64 in $ort_dir)" >&2
