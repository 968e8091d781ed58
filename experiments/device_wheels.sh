#!/usr/bin/env bash
# Builds the git-ignored carry folders for the device's rendering stages (gpu_simclip.sh,
# gpu_skill.sh) on a fresh checkout: .whl_clip/ (Python 3.12 wheels, MuJoCo and PyOpenGL trimmed
# so tracked tree + carry stays under the 64 MiB a device call carries) and .gl/ (Debian glvnd
# debs for NVIDIA EGL). `WITH_MJX=1` also builds .whl/ (mujoco-mjx for the MJX stages).
# Why each part is cut: docs/notes/device-time.md.
#
#   bash experiments/device_wheels.sh
set -euo pipefail
cd "$(dirname "$0")/.."
for d in /.whl/ /.whl_clip/ /.gl/; do
  grep -qxF "$d" .git/info/exclude 2>/dev/null || echo "$d" >> .git/info/exclude
done
download() {  # download DIR PKG...
  local dir=$1; shift
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 -d "$dir" "$@"
}
# trim WHEEL PATTERN...: drop the members matching any regex and their RECORD rows, re-zip.
trim() {
  python3 - "$@" <<'PY'
import csv, io, re, sys, zipfile, os
path, patterns = sys.argv[1], [re.compile(p) for p in sys.argv[2:]]
tmp = path + ".tmp"
with zipfile.ZipFile(path) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
    kept = {n for n in src.namelist() if not any(p.search(n) for p in patterns)}
    for name in src.namelist():
        if name not in kept:
            continue
        data = src.read(name)
        if name.endswith(".dist-info/RECORD"):
            rows = [r for r in csv.reader(io.StringIO(data.decode())) if r and r[0] in kept | {name}]
            out = io.StringIO(); csv.writer(out, lineterminator="\n").writerows(rows)
            data = out.getvalue().encode()
        dst.writestr(src.getinfo(name), data)
os.replace(tmp, path)
print(f"{os.path.basename(path)}: {os.path.getsize(path) / 1e6:.1f} MB")
PY
}
rm -rf .whl_clip && mkdir -p .whl_clip
download .whl_clip mujoco==3.17.0 tyro docstring_parser typeguard shtab tensorboardx PyOpenGL==3.1.9
trim .whl_clip/mujoco-*.whl '^mujoco/experimental/' '^mujoco/include/' '^mujoco/testdata/' '_test\.py$' \
  '^mujoco/_render_filament' '^mujoco/mjrf\.py$' '^mujoco/_simulate' '^mujoco/viewer\.py$' \
  '^mujoco/plugin/' '^mujoco/_rollout' '^mujoco/rollout\.py$' '^mujoco/_batch' '^mujoco/batch\.py$'
# The WBC controller's kinematics run in MJX (collection and evaluation need it too): mjx without
# its test models, integration tests and codegen, and trimesh (imported by mjx's mesh module).
download .whl_clip mujoco-mjx==3.17.0 trimesh
trim .whl_clip/mujoco_mjx-*.whl '^mujoco/mjx/test_data/' '^mujoco/mjx/integration_test/' \
  '_test\.py$' '^mujoco/mjx/codegen/'
trim .whl_clip/[Pp]y[Oo]pen[Gg][Ll]-*.whl '^OpenGL/DLLS/' '^OpenGL/WGL/' '^OpenGL/raw/WGL/' \
  '^OpenGL/GLES[123]/' '^OpenGL/raw/GLES[123]/'
rm -rf .gl && mkdir -p .gl
(cd .gl && apt-get download -qq libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
if [ "${WITH_MJX:-0}" = 1 ]; then
  rm -rf .whl && mkdir -p .whl && cp .whl_clip/*.whl .whl/
  download .whl brax==0.14.2 jaxopt ml-collections mediapy
fi
du -sh .whl_clip .gl ${WITH_MJX:+.whl} 2>/dev/null
