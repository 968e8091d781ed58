# Sourced by the device-call scripts (gpu_benchmarks.sh, gpu_wbc_run.sh), with OUT set and made:
# installs the carried wheels and writes the card and commit to $OUT/gpu.txt.
#
# Wheels: any .whl*/ folders that were carried (.whl/ core, .whl_anchor/, .whl_lerobot/, ... as
# gpu_benchmarks.sh lists); a wheel found in two of them is installed once (e.g. .whl_bench/, a
# copy of .whl/ without h5py that fits the `wbc` stage's upload with .whl_anchor/).
# WHEELS=none skips the install, for a check on a machine that has the packages (the wheels are
# for the device's Python 3.12).
if [ "${WHEELS:-}" != none ]; then
  mapfile -t wheels < <(ls .whl*/*.whl 2>/dev/null | awk -F/ '!seen[$NF]++')
  if [ ${#wheels[@]} -gt 0 ]; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
      "${wheels[@]}" || exit 1
    export PYTHONPATH=/tmp/site:$PWD
  fi
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >"$OUT/gpu.txt" 2>&1
git rev-parse HEAD >>"$OUT/gpu.txt" 2>/dev/null

# NVIDIA EGL for MuJoCo rendering from the carried glvnd debs (.gl/), for the stages that render.
# Only on an NVIDIA machine: on a CPU machine the unpacked loaders and the vendor file replace
# Mesa's EGL.
nvidia_egl() {
  if [ -d .gl ] && command -v nvidia-smi >/dev/null; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
    export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/share/glvnd/egl_vendor.d/10_nvidia.json
    [ -f "$__EGL_VENDOR_LIBRARY_FILENAMES" ] ||
      export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
  fi
}
