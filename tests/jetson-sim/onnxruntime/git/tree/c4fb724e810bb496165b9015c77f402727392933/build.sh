#!/bin/bash
# Jetson simulator (tests only): a stand-in for ONNX Runtime 1.20.0's build.sh (see
# tests/jetson-sim/onnxruntime/README.md for what it refuses and why).
STATE=/opt/jetson-sim
echo "build.sh $*" >> "$STATE/calls.log"
installed() { awk -v p="$1" '$1==p {found=1} END {exit !found}' "$STATE/packages"; }
fail() { echo "$*" >&2; exit 1; }
known=" --config --update --build --parallel --build_wheel --build_shared_lib --skip_tests --allow_running_as_root \
--use_tensorrt --cuda_home --cudnn_home --tensorrt_home --cmake_extra_defines --skip_submodule_sync --build_dir "
takes_value=" --config --parallel --cuda_home --cudnn_home --tensorrt_home --build_dir "
declare -A opt
args=("$@"); i=0
while [ $i -lt ${#args[@]} ]; do
    a="${args[$i]}"
    if [[ "$a" != --* ]] || [[ "$known" != *" $a "* ]]; then
        echo "usage: build.py [-h] [--build_dir BUILD_DIR] [--config {Debug,MinSizeRel,Release,RelWithDebInfo}] ..." >&2
        echo "build.py: error: unrecognized arguments: $a" >&2; exit 2
    fi
    if [[ "$takes_value" == *" $a "* ]]; then opt[$a]="${args[$((i+1))]}"; i=$((i+2))
    elif [ "$a" = --cmake_extra_defines ]; then
        i=$((i+1)); while [ $i -lt ${#args[@]} ] && [[ "${args[$i]}" != --* ]]; do opt[defines]+=" ${args[$i]}"; i=$((i+1)); done
    else opt[$a]=1; i=$((i+1)); fi
done
if [ "$(id -u)" = 0 ] && [ -z "${opt[--allow_running_as_root]}" ]; then
    fail "build.py: error: Running as root is not allowed. If you really want to do that, use '--allow_running_as_root'."
fi
cm=$(cmake --version 2>/dev/null | sed -n 's/^cmake version \([0-9.]*\).*/\1/p')
if [ -z "$cm" ] || [ "$(printf '%s\n%s\n' 3.28 "$cm" | sort -V | head -1)" != 3.28 ]; then
    echo "CMake Error at CMakeLists.txt:6 (cmake_minimum_required):" >&2
    fail "  CMake 3.28 or higher is required.  You are running version ${cm:-none}"
fi
codename=$(cat "$STATE/codename" 2>/dev/null || echo jammy)
if [ -n "${opt[--use_tensorrt]}" ]; then
    [ -n "${opt[--tensorrt_home]}" ] || fail "build.py: error: tensorrt_home paths must be specified when --use_tensorrt is given"
    installed tensorrt || fail "CMake Error: TensorRT not found: no libnvinfer.so under ${opt[--tensorrt_home]}"
    cuda="${opt[--cuda_home]}"
    v="${cuda#/usr/local/cuda-}"
    [ -n "$cuda" ] && [ "$v" != "$cuda" ] && installed "cuda-nvcc-${v/./-}" \
        || fail "CMake Error: No CMAKE_CUDA_COMPILER could be found (--cuda_home ${cuda:-unset} has no nvcc)"
    if [ "$(printf '%s\n%s\n' 11.8 "$v" | sort -V | head -1)" != 11.8 ]; then
        fail "nvcc fatal: the sources of ONNX Runtime 1.20 need CUDA 11.8 or newer (CUDA $v)"
    fi
    if [ "$codename" = focal ] && { [[ "${CXX:-g++}" != g++-1[0-9]* ]] || ! installed "${CXX}"; }; then
        fail "error: ONNX Runtime 1.20 does not build with GCC 9.4 (CXX=${CXX:-g++}): GCC>9.4 is required on JetPack 5"
    fi
    [[ "${opt[defines]}" == *CMAKE_CUDA_ARCHITECTURES=87* ]] || fail "nvcc fatal: no kernel image for sm_87 (CMAKE_CUDA_ARCHITECTURES)"
fi
[ -n "${opt[--build_wheel]}" ] || exit 0
py=$([ "$codename" = focal ] && echo cp38 || echo cp310)
dist="build/Linux/${opt[--config]:-Debug}/dist"
mkdir -p "$dist"
/usr/bin/python3 - "$dist/onnxruntime_gpu-1.20.0-$py-$py-linux_aarch64.whl" <<'PY'
import sys, zipfile
with zipfile.ZipFile(sys.argv[1], "w") as z:
    for n in ["onnxruntime/__init__.py", "onnxruntime/capi/libonnxruntime.so.1.20.0",
              "onnxruntime/capi/libonnxruntime_providers_shared.so",
              "onnxruntime/capi/libonnxruntime_providers_cuda.so",
              "onnxruntime/capi/libonnxruntime_providers_tensorrt.so"]:
        z.writestr(n, "stand-in\n")
PY
echo "Build complete"
