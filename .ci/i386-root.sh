#!/usr/bin/env bash
# The robot's platform, checked in CI: builds (or reuses) a Debian 12 i386 root holding only the
# distro packages the robot has, installs darwind into a throwaway overlay of that root with
# `pip install --no-deps`, and runs the test suite minus the physics and soak tests there under
# `setarch i686` (32-bit Python 3.11.2, numpy 1.24, OpenCV 4.6, pytest 7.2, as on the Atom).
#
# Usage: bash .ci/i386-root.sh [extra pytest arguments]
#        bash .ci/i386-root.sh --root-only   (build or reuse the root, print its path, run nothing)
#        bash .ci/i386-root.sh --exec COMMAND [ARGS]
# Exits 0 only if the tests ran inside the root and passed. Needs root. See docs/ci.md.
# --exec runs COMMAND on the host instead of installing darwind and the tests: the overlay's
# path is in $DARWIND_I386_OVERLAY, the bash function in_root (a command inside it as the robot
# would run it) is exported, and COMMAND's exit status is the script's (.ci/deb-check.sh).
#
# Environment:
#   DARWIND_I386_CACHE    where the root is kept between runs (default /var/cache/darwind)
#   DARWIND_I386_MIRROR   Debian mirror URL (default: the host's apt source for bookworm)
#   DARWIND_I386_TIMEOUT  seconds the test run may take inside the root (default 1800)
set -euo pipefail

readonly SUITE=bookworm ARCH=i386 VARIANT=minbase
# What the robot installs (README, "Installing on the robot"), plus the test runners.
readonly ROBOT_PACKAGES=(python3 python3-numpy python3-opencv python3-serial python3-yaml
                         python3-pytest python3-hypothesis)
# What `pip install --no-deps --no-build-isolation --no-index .` needs to build darwind.
readonly BUILD_PACKAGES=(python3-pip python3-setuptools python3-wheel)
readonly KEYRING=/usr/share/keyrings/debian-archive-keyring.gpg
readonly STAMP_NAME=.darwind-root-stamp
readonly SRC_IN_ROOT=/opt/darwind-src
readonly CHROOT_PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

CACHE=${DARWIND_I386_CACHE:-/var/cache/darwind}
ROOT=$CACHE/$ARCH-$SUITE
BUILD_LOG=$ROOT.build.log
TEST_TIMEOUT=${DARWIND_I386_TIMEOUT:-1800}
SCRIPT=$(readlink -f "${BASH_SOURCE[0]}")
REPO=$(dirname "$(dirname "$SCRIPT")")
export PATH=$PATH:/usr/sbin:/sbin

ROOT_ONLY=0
if [[ ${1:-} == --root-only ]]; then
    ROOT_ONLY=1
fi

die() { echo "i386-root: error: $*" >&2; exit 1; }
say() { echo "i386-root: $*"; }

[[ $EUID -eq 0 ]] || die "must run as root (debootstrap, chroot and mounts need it)"

# Everything below runs in a private mount namespace: every mount made here (ours and the ones
# debootstrap makes in its target) disappears with this process even if it is killed, so nothing
# is ever left mounted on the host. The EXIT trap also unmounts in order on any exit.
if [[ ${DARWIND_I386_NAMESPACE:-} != "$$" ]]; then
    DARWIND_I386_NAMESPACE=$$ exec unshare --mount --propagation private -- bash "$SCRIPT" "$@"
fi

exec_command=()
if [[ ${1:-} == --exec ]]; then
    shift
    [[ $# -gt 0 ]] || die "--exec needs a command"
    exec_command=("$@")
    set --
fi

run_dir=$CACHE/run
merged=$run_dir/root

# Ends everything still running in this mount namespace (only this script's descendants are in
# it: debootstrap, and whatever the tests started inside the root, daemons included), then
# unmounts what this run mounted, deepest first.
cleanup() {
    local status=$? proc own_ns
    trap - EXIT INT TERM HUP
    own_ns=$(readlink /proc/self/ns/mnt)
    for proc in /proc/[0-9]*; do
        if [[ ${proc#/proc/} != "$$" && $(readlink "$proc/ns/mnt" 2>/dev/null) == "$own_ns" ]]; then
            kill -KILL "${proc#/proc/}" 2>/dev/null || true
        fi
    done
    unmount_under "$run_dir"
    unmount_under "$ROOT.tmp"
    exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM HUP

# Runs a long command so that a signal to this script is handled at once, not after it ends.
interruptible() {
    "$@" &
    wait "$!"
}

# The stamp records how the root was made; a root whose stamp differs is rebuilt.
recipe() {
    printf 'suite=%s arch=%s variant=%s\n' "$SUITE" "$ARCH" "$VARIANT"
    printf 'packages=%s\n' "${ROBOT_PACKAGES[*]} ${BUILD_PACKAGES[*]}"
}

# Mount points at or below $1 in this namespace, deepest first.
mounts_under() {
    awk -v d="$1" '$5 == d || index($5, d "/") == 1 { print $5 }' /proc/self/mountinfo | sort -r
}

unmount_under() {
    local target
    while read -r target; do
        umount "$target" || umount --lazy "$target" || echo "i386-root: warning: could not unmount $target" >&2
    done < <(mounts_under "$1")
}

# rm -rf that refuses to descend into anything still mounted (a bound /dev above all).
remove_tree() {
    unmount_under "$1"
    [[ -z $(mounts_under "$1") ]] || die "$1 still has mounts; not removing it"
    rm -rf --one-file-system "$1"
}

# The host's apt source for $SUITE (one-line .list or deb822 .sources), unless overridden.
debian_mirror() {
    if [[ -n ${DARWIND_I386_MIRROR:-} ]]; then
        echo "$DARWIND_I386_MIRROR"
        return
    fi
    local files=() file uri
    for file in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
        if [[ -f $file ]]; then files+=("$file"); fi
    done
    [[ ${#files[@]} -gt 0 ]] || die "no apt sources in /etc/apt; set DARWIND_I386_MIRROR to a Debian mirror URL"
    uri=$(awk -v suite="$SUITE" '
        function word(list, w) { return (" " list " ") ~ (" " w " ") }
        function flush() {
            if (word(types, "deb") && word(suites, suite) && tolower(enabled) != "no" && uris != "") {
                split(uris, u, " "); print u[1]
            }
            types = uris = suites = enabled = key = ""
        }
        FNR == 1 { flush() }
        FILENAME ~ /\.list$/ || FILENAME == "/etc/apt/sources.list" {
            if ($1 != "deb") next
            i = 2
            if ($i ~ /^\[/) { while ($i !~ /\]$/ && i < NF) i++; i++ }
            if ($(i + 1) == suite) print $i
            next
        }
        /^[ \t]*#/ { next }
        /^[ \t]*$/ { flush(); next }
        /^[ \t]/ { if (key == "uris") uris = uris " " $0; else if (key == "suites") suites = suites " " $0; next }
        {
            key = tolower($1); sub(/:$/, "", key)
            value = $0; sub(/^[^:]*:[ \t]*/, "", value)
            if (key == "types") types = value
            else if (key == "uris") uris = value
            else if (key == "suites") suites = value
            else if (key == "enabled") enabled = value
        }
        END { flush() }
    ' "${files[@]}" | head -n 1)
    [[ -n $uri ]] || die "no '$SUITE' apt source in /etc/apt/sources.list*; set DARWIND_I386_MIRROR to a Debian mirror URL"
    echo "$uri"
}

ensure_debootstrap() {
    if command -v debootstrap >/dev/null && [[ -f $KEYRING ]]; then
        return
    fi
    say "installing debootstrap and debian-archive-keyring with apt-get"
    { apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q debootstrap debian-archive-keyring; } \
        >"$CACHE/apt-get.log" 2>&1 ||
        { tail -n 20 "$CACHE/apt-get.log" >&2; die "apt-get could not install debootstrap: see $CACHE/apt-get.log"; }
}

# Runs a command inside root $1 as the robot would: 32-bit personality, clean environment.
in_root() {
    local root=$1
    shift
    local env=(PATH="$CHROOT_PATH" HOME=/root LANG=C.UTF-8)
    local name
    for name in CI OPENBLAS_CORETYPE OPENBLAS_L2_SIZE; do
        [[ -z ${!name:-} ]] || env+=("$name=${!name}")
    done
    setarch i686 chroot "$root" /usr/bin/env -i "${env[@]}" "$@" 9>&-
}

# Imports everything the tests rely on and prints the versions; fails if the root is unusable.
print_versions() {
    in_root "$1" python3 -B -c '
import importlib.metadata, platform, struct
import numpy, cv2, serial, yaml, pytest, hypothesis
with open("/etc/debian_version") as f:
    print("debian", f.read().strip())
print("python3", platform.python_version(), "(%d-bit, %s)" % (struct.calcsize("P") * 8, platform.machine()))
print("numpy", numpy.__version__)
print("cv2", cv2.__version__)
print("pytest", pytest.__version__)
print("pyserial", serial.__version__)
print("yaml", yaml.__version__)
print("hypothesis", hypothesis.__version__)
print(*("%s %s" % (name, importlib.metadata.version(name)) for name in ("pip", "setuptools", "wheel")))
'
}

# Builds the root into $ROOT.tmp and renames it to $ROOT only once it is complete and works, so
# an interrupted or failed build is never reused.
build_root() {
    local tmp=$ROOT.tmp mirror includes start=$SECONDS
    ensure_debootstrap
    mirror=$(debian_mirror)
    includes=$(IFS=,; echo "${ROBOT_PACKAGES[*]},${BUILD_PACKAGES[*]}")
    if [[ -e $tmp ]]; then
        say "removing unfinished build $tmp"
        remove_tree "$tmp"
    fi
    mkdir -p "$CACHE/debs"
    say "building $ARCH $SUITE root from $mirror (log: $BUILD_LOG)"
    if ! interruptible debootstrap --arch="$ARCH" --variant="$VARIANT" --include="$includes" --keyring="$KEYRING" \
            --cache-dir="$CACHE/debs" "$SUITE" "$tmp" "$mirror" >"$BUILD_LOG" 2>&1 9>&-; then
        unmount_under "$tmp"
        if [[ -f $tmp/debootstrap/debootstrap.log ]]; then
            { echo "--- $tmp/debootstrap/debootstrap.log"; cat "$tmp/debootstrap/debootstrap.log"; } >>"$BUILD_LOG"
        fi
        tail -n 20 "$BUILD_LOG" >&2
        die "debootstrap failed: see $BUILD_LOG; is the Debian mirror $mirror reachable?"
    fi
    unmount_under "$tmp"
    print_versions "$tmp" >/dev/null || die "the new root at $tmp cannot import the robot's packages; see $BUILD_LOG"
    recipe >"$tmp/$STAMP_NAME"
    if [[ -e $ROOT ]]; then
        remove_tree "$ROOT"
    fi
    mv "$tmp" "$ROOT"
    say "built $ROOT in $((SECONDS - start)) s"
}

stamp_matches() {
    [[ -f $ROOT/$STAMP_NAME ]] && [[ $(<"$ROOT/$STAMP_NAME") == "$(recipe)" ]]
}

# The root is shared by concurrent runs on this machine: it is checked and (re)built under an
# exclusive lock and used under a shared one, so no run rebuilds it under another's tests.
mkdir -p "$CACHE"
exec 9>"$CACHE/$ARCH-$SUITE.lock"
while true; do
    flock --exclusive 9
    if stamp_matches && versions=$(print_versions "$ROOT" 2>&1); then
        say "reusing $ROOT"
    else
        if stamp_matches; then
            printf '%s\n' "$versions" >&2
            say "the root at $ROOT is broken; rebuilding it"
        else
            say "no usable root at $ROOT (missing, unfinished or built for other packages)"
        fi
        build_root
        versions=$(print_versions "$ROOT")
    fi
    flock --shared 9
    stamp_matches && break
done
say "versions inside the root:"
printf '%s\n' "$versions" | sed 's/^/  /'
if ((ROOT_ONLY)); then
    echo "$ROOT"
    exit 0
fi

# A throwaway overlay of the root on a tmpfs: the install and the tests write only there, the
# cached root stays as built, and concurrent runs do not see each other.
mkdir -p "$run_dir"
mount -t tmpfs -o size=4g,mode=0755 darwind-i386-run "$run_dir"
mkdir "$run_dir/upper" "$run_dir/work" "$merged"
mount -t overlay darwind-i386 -o "lowerdir=$ROOT,upperdir=$run_dir/upper,workdir=$run_dir/work" "$merged"
for fs in proc sys dev dev/pts dev/shm; do
    mount --bind "/$fs" "$merged/$fs"
done

if [[ ${#exec_command[@]} -gt 0 ]]; then
    say "running ${exec_command[*]} against the overlay"
    export CHROOT_PATH
    export -f in_root
    set +e
    DARWIND_I386_OVERLAY=$merged interruptible "${exec_command[@]}"
    status=$?
    set -e
    exit "$status"
fi

# The project as it is in this work tree: tracked files plus new files not ignored by git (no
# .git, venvs or build output); a tracked file deleted in the work tree is left out with a warning.
git -C "$REPO" rev-parse --is-inside-work-tree >/dev/null 2>&1 || die "$REPO is not a git work tree"
say "darwind source: $REPO at $(git -C "$REPO" rev-parse --short HEAD)$(
    [[ -z $(git -C "$REPO" status --porcelain) ]] || echo ' plus uncommitted changes')"
mkdir -p "$merged$SRC_IN_ROOT"
git -C "$REPO" ls-files -z --cached --others --exclude-standard |
    tar -C "$REPO" --null --files-from=- --ignore-failed-read -cf - | tar -C "$merged$SRC_IN_ROOT" -xf -

say "installing darwind inside the root"
in_root "$merged" sh -c "cd $SRC_IN_ROOT && exec python3 -m pip install --no-deps --no-build-isolation --no-index \
    --break-system-packages --root-user-action=ignore --disable-pip-version-check --quiet ." ||
    die "pip install --no-deps of darwind failed inside the $ARCH root"
in_root "$merged" sh -c 'cd / && exec python3 -c "
import importlib.metadata, darwind
from darwind.robot.calibration import DEFAULT_PATH
print(\"  darwind\", importlib.metadata.version(\"darwind\"), \"installed at\", darwind.__path__[0])
assert DEFAULT_PATH.exists(), \"the stock calibration is not where the installed darwind looks\"
print(\"  stock calibration at\", DEFAULT_PATH)
"' || die "darwind was installed but does not import, or finds no stock calibration, inside the $ARCH root"
echo "  uname -m: $(in_root "$merged" uname -m)"

say "running the tests inside the root: pytest -m 'not physics and not soak and not perf and not slow'${*:+ $*}"
set +e
# shellcheck disable=SC2016  # $0 and $@ expand inside the root's sh
interruptible in_root "$merged" timeout --kill-after=30 "$TEST_TIMEOUT" sh -c \
    'cd "$0" && exec python3 -m pytest -q -rfEs -p no:cacheprovider -m "not physics and not soak and not perf and not slow" "$@"' \
    "$SRC_IN_ROOT" "$@"
status=$?
set -e
case $status in
    0) say "tests passed inside the $ARCH root" ;;
    5) die "pytest collected no tests inside the $ARCH root (exit 5)" ;;
    124|137) die "tests inside the $ARCH root timed out after $TEST_TIMEOUT s or were killed" ;;
    *) die "tests failed inside the $ARCH root (pytest exit $status)" ;;
esac
