#!/usr/bin/env bash
# Builds the robot's binary: pepper-kit for the Jetson (aarch64, no `host` feature), linked by
# zig against glibc 2.31 (cargo-zigbuild's `aarch64-unknown-linux-gnu.2.31` target) so that it
# starts on JetPack 5 (Ubuntu 20.04, glibc 2.31) and JetPack 6 (Ubuntu 22.04, glibc 2.35).
# Debian 12's own cross gcc links against its glibc 2.36: that binary needs GLIBC_2.34 and does
# not start on JetPack 5. Needs tests/setup.sh first (the aarch64 Rust target; cargo-zigbuild
# and zig in .venv). Extra arguments go to cargo. Prints the binary's path on stdout:
# target/aarch64-unknown-linux-gnu/release/pepper-kit.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ ! -x .venv/bin/cargo-zigbuild ] || ! .venv/bin/python -m ziglang version >/dev/null 2>&1; then
    echo "error: cargo-zigbuild or zig missing in .venv: run bash tests/setup.sh first" >&2
    exit 3
fi
if ! rustup target list --installed 2>/dev/null | grep -qx aarch64-unknown-linux-gnu; then
    echo "error: the Rust target aarch64-unknown-linux-gnu is not installed: run bash tests/setup.sh first" >&2
    exit 3
fi
# zig compiles the C code too (OpenSSL, ring) against glibc 2.31's headers: no other compiler
# from the environment.
unset CC_aarch64_unknown_linux_gnu CXX_aarch64_unknown_linux_gnu AR_aarch64_unknown_linux_gnu \
    CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER
# cargo-zigbuild finds zig as `python3 -m ziglang`: the venv's python3 first.
export PATH="$PWD/.venv/bin:$PATH"
cargo zigbuild --release --target aarch64-unknown-linux-gnu.2.31 --no-default-features "$@" >&2
echo "target/aarch64-unknown-linux-gnu/release/pepper-kit"
