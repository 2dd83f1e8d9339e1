#!/usr/bin/env bash
# Install the two peer stabilizers used by the peer-comparison benchmarks.
#
#   (a) Debian's ffmpeg, whose build links libvidstab (filters vidstabdetect /
#       vidstabtransform), and
#   (b) python vidstab 1.7.4 (PyPI "vidstab") in its OWN virtual environment at
#       benchmarks/_work/peer-venv, with OpenCV 4.x (imutils, which vidstab
#       imports, does not work with OpenCV 5) and a numpy that matches it.
#
# Idempotent: re-running skips what is already in place.  Needs root for apt.
# Nothing is installed into the project's own .venv.
#
# Environment overrides:
#   PEER_PYTHON   interpreter used to create the peer venv (default: python3)
#   PEER_VENV     venv location (default: benchmarks/_work/peer-venv)
#   SKIP_APT=1    do not touch apt (ffmpeg must already be on PATH)
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
PEER_VENV="${PEER_VENV:-$HERE/_work/peer-venv}"
PEER_PYTHON="${PEER_PYTHON:-python3}"

VIDSTAB_VERSION="1.7.4"
# vidstab 1.7.4 -> imutils -> OpenCV 4.x API.  numpy<2: opencv 4.x wheels before
# 4.10 are built against numpy 1.x; the 4.10/4.11 wheels accept numpy 2 but
# pinning numpy 1.26 keeps the whole peer env on one well-trodden combination.
PEER_PIP_REQS=(
  "vidstab==${VIDSTAB_VERSION}"
  "opencv-python-headless>=4.8,<5"
  "numpy>=1.24,<2"
)

log() { printf '[setup_peers] %s\n' "$*"; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

# ---------------------------------------------------------------- (a) ffmpeg
have_vidstab_ffmpeg() {
  command -v ffmpeg >/dev/null 2>&1 || return 1
  local f
  f="$(ffmpeg -hide_banner -filters 2>/dev/null | grep vidstab || true)"
  grep -q vidstabdetect <<<"$f" && grep -q vidstabtransform <<<"$f"
}

APT_UPDATED=0
apt_install() {
  if [ "${SKIP_APT:-0}" = 1 ]; then
    log "SKIP_APT=1 but missing: $*"; return 1
  fi
  if [ "$APT_UPDATED" = 0 ]; then
    log "apt-get update"
    as_root apt-get update -q
    APT_UPDATED=1
  fi
  log "apt-get install $*"
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "$@"
}

if have_vidstab_ffmpeg; then
  log "ffmpeg with vid.stab already present: $(command -v ffmpeg)"
else
  apt_install ffmpeg
  if ! have_vidstab_ffmpeg; then
    log "ERROR: installed ffmpeg lacks vidstabdetect/vidstabtransform filters"
    ffmpeg -hide_banner -filters 2>/dev/null | grep -i stab || true
    exit 1
  fi
fi
log "ffmpeg: $(ffmpeg -hide_banner -version | head -1)"
ffmpeg -hide_banner -filters 2>/dev/null | grep vidstab | sed 's/^/[setup_peers]   /'
encoders="$(ffmpeg -hide_banner -encoders 2>/dev/null || true)"  # grep -q on a pipe would SIGPIPE ffmpeg under pipefail
if ! grep -q libx264 <<<"$encoders"; then
  log "ERROR: ffmpeg lacks the libx264 encoder"; exit 1
fi

# ------------------------------------------------------ (b) python vidstab venv
peer_ok() {
  [ -x "$PEER_VENV/bin/python" ] || return 1
  "$PEER_VENV/bin/python" - <<EOF >/dev/null 2>&1
import importlib.metadata as md, cv2, numpy, vidstab
assert md.version("vidstab") == "${VIDSTAB_VERSION}", md.version("vidstab")
assert cv2.__version__.startswith("4."), cv2.__version__
from vidstab import VidStab
VidStab(kp_method="GFTT")
EOF
}

if peer_ok; then
  log "peer venv already OK: $PEER_VENV"
else
  if ! "$PEER_PYTHON" -c 'import venv, ensurepip' >/dev/null 2>&1; then
    # Debian's python3 splits venv/ensurepip into python3-venv.
    apt_install python3-venv
  fi
  if [ ! -x "$PEER_VENV/bin/python" ]; then
    log "creating venv $PEER_VENV with $PEER_PYTHON ($("$PEER_PYTHON" --version 2>&1))"
    mkdir -p "$(dirname "$PEER_VENV")"
    "$PEER_PYTHON" -m venv "$PEER_VENV"
  fi
  "$PEER_VENV/bin/python" -m pip install -q --upgrade pip
  log "pip install ${PEER_PIP_REQS[*]}"
  "$PEER_VENV/bin/python" -m pip install -q "${PEER_PIP_REQS[@]}"
  if ! peer_ok; then
    log "ERROR: python vidstab does not import in $PEER_VENV"
    "$PEER_VENV/bin/python" -c "import vidstab" || true
    exit 1
  fi
fi
"$PEER_VENV/bin/python" - <<'EOF' | sed 's/^/[setup_peers]   /'
import importlib.metadata as md, cv2, numpy
print("vidstab", md.version("vidstab"), "| opencv", cv2.__version__,
      "| numpy", numpy.__version__, "| imutils", md.version("imutils"))
EOF
log "done"
