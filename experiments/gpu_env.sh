# Sourced by the experiments/gpu_*.sh device-call scripts: install the carried wheels (.whl/ or $WHEELS,
# see ../shared/device/fetch-wheels) into /tmp/site, put them and the checkout on PYTHONPATH,
# print the card. Sets OUT (the device tool's result folder) if unset.
set -uo pipefail
export PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
# once per machine and wheel dir: a second script of the same call must not reinstall under running
# processes, but a warm machine that installed another dir's wheels installs this one's too
mark=/tmp/site/.installed_$(basename ${WHEELS:-.whl})
if [ ! -f $mark ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site ${WHEELS:-.whl}/*.whl >/dev/null 2>&1 || { echo "wheel install failed"; exit 1; }
  touch $mark
fi
export PYTHONPATH=/tmp/site:$PWD
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
