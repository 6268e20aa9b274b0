#!/bin/bash
# Builds ONNX Runtime's onnxruntime-gpu wheel at its pinned commit with the TensorRT and CUDA
# providers, as ONNX Runtime's build documentation does it for Jetson, and installs it into the
# runtime's venv (/opt/pepper-kit/.venv), from the file, without its Python dependencies.
# Usage: build-onnxruntime.sh URL REF COMMIT VERSION CUDA_HOME GCC
#   CUDA_HOME: /usr/local/cuda-X.Y, chosen by provision (11.8 or newer).
#   GCC: the GCC major version to build with on Ubuntu 20.04 (the pin's min_gcc, 10).
set -euo pipefail
url="$1"; ref="$2"; commit="$3"; version="$4"; cuda="$5"; gcc="$6"
here=/opt/pepper-kit/provisioning
work=/opt/pepper-kit/build
venv=/opt/pepper-kit/.venv
mkdir -p "$work"
cd "$work"
bash "$here/fetch-pinned.sh" "$url" "$ref" "$commit" onnxruntime
git -C onnxruntime submodule update --init --recursive
# CMake 3.28 (Ubuntu's is older): PyPI's wheel, hash-checked, in a build venv of its own.
[ -x "$work/cmake-venv/bin/python" ] || python3 -m venv "$work/cmake-venv"
"$work/cmake-venv/bin/python" -m pip install --require-hashes --no-deps -r "$here/onnxruntime-cmake.txt"
# The build runs as root (sudo), whose PATH has no CUDA: name nvcc and put the build's cmake first.
export PATH="$work/cmake-venv/bin:$cuda/bin:$PATH" CUDACXX="$cuda/bin/nvcc"
# GCC > 9.4 (ONNX Runtime 1.17 and newer on JetPack 5): Ubuntu 20.04's default is 9.4.
. /etc/os-release
if [ "$VERSION_ID" = 20.04 ]; then
    export CC="gcc-$gcc" CXX="g++-$gcc" CUDAHOSTCXX="g++-$gcc"
fi
cd onnxruntime
rm -rf build/Linux/Release/dist
# --parallel 2: an 8 GB Orin Nano runs out of memory with more CUDA compilers at once.
./build.sh --config Release --update --build --parallel 2 --build_wheel --build_shared_lib \
    --skip_tests --allow_running_as_root \
    --use_tensorrt --cuda_home "$cuda" --cudnn_home /usr/lib/aarch64-linux-gnu \
    --tensorrt_home /usr/lib/aarch64-linux-gnu \
    --cmake_extra_defines CMAKE_CUDA_ARCHITECTURES=87 onnxruntime_BUILD_UNIT_TESTS=OFF \
    onnxruntime_USE_FLASH_ATTENTION=OFF onnxruntime_USE_MEMORY_EFFICIENT_ATTENTION=OFF
wheel=$(ls build/Linux/Release/dist/onnxruntime_gpu-"$version"-*.whl)
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install --no-deps --no-index -- "$wheel"
mkdir -p /opt/pepper-kit/stamps
echo "onnxruntime=${version} commit=${commit} cuda=${cuda}" > /opt/pepper-kit/stamps/onnxruntime
