#!/usr/bin/env bash
# remora installer, run from an unpacked bundle (scripts/build-aarch64 makes
# dist/remora-<version>-aarch64.tar.gz; this script is its install.sh).
#
#   sudo ./install.sh [--realtime] [--no-enable] [--no-start]   install, or upgrade in place
#   sudo ./install.sh --rollback                                  back to the previous release
#   sudo ./install.sh --uninstall [--purge]                       remove (purge: config, flight
#                                                                 logs and the remora user too)
#   DESTDIR=/tmp/root ./install.sh                                stage into a folder: no user,
#                                                                 no systemctl, nothing started
#
# Layout (PREFIX=/opt/remora):
#   /opt/remora/releases/<version>/{bin,venv,VERSION}   one folder per installed release
#   /opt/remora/current -> releases/<version>           what the units run; switched atomically
#   /opt/remora/previous -> releases/<older>            what --rollback switches back to
#   /usr/local/bin/remora -> /opt/remora/current/bin/remora
#   /etc/remora/remora.toml                             config (kept on upgrade; new defaults
#                                                       beside it as remora.toml.new)
#   /etc/systemd/system/remora-*.service, remora.target (+ remora-<name>.service.d/
#   50-realtime.conf with --realtime); /etc/sysusers.d/remora.conf; /etc/tmpfiles.d/remora.conf
#   /var/lib/remora/flights                             flight logs (the recorder's)
# The vision package gets a virtual environment built from the bundle's wheels only (no network,
# no compiler): python3 -m venv --without-pip, then pip run from its own wheel. Into a DESTDIR on
# another architecture (tests on x86_64), the aarch64 wheels are unpacked with pip's
# --platform/--target instead, so the staged tree is the board's.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
DESTDIR=${DESTDIR:-}
PREFIX=${PREFIX:-/opt/remora}
case "$PREFIX" in /?*) ;; *) echo "install.sh: PREFIX must be an absolute folder" >&2; exit 2 ;; esac
PYTHON=${PYTHON:-/usr/bin/python3}
[ -x "$PYTHON" ] || PYTHON=$(command -v python3)
unitdir=/etc/systemd/system
units=(remora-recorder remora-mavlink remora-vision remora-estimator remora-supervisor
       remora-guidance remora-control)
# installed, not wanted by remora.target (graph::optional_vehicle_processes): started by hand
optional_units=(remora-viewer)
# the processes with a realtime_priority in the graph (`remora graph --json`; tests/deploy checks)
realtime_units=(remora-recorder remora-estimator remora-guidance remora-control remora-mavlink)

mode=install realtime=0 enable=1 start=1 purge=0
for arg in "$@"; do
    case "$arg" in
        --realtime) realtime=1 ;;
        --no-enable) enable=0 ;;
        --no-start) start=0 ;;
        --rollback) mode=rollback ;;
        --uninstall) mode=uninstall ;;
        --purge) purge=1 ;;
        -h|--help) sed -n '2,28p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown option $arg (see --help)" >&2; exit 2 ;;
    esac
done

say() { echo "install.sh: $*"; }
die() { echo "install.sh: error: $*" >&2; exit 1; }
live() { [ -z "$DESTDIR" ]; }   # acting on this machine (not staging into a folder)
systemctl_() { if live && command -v systemctl >/dev/null && [ -d /run/systemd/system ]; then systemctl "$@"; fi; }
if live && [ "$(id -u)" -ne 0 ]; then die "run as root (or set DESTDIR to stage into a folder)"; fi
root=$DESTDIR

switch_to() {  # switch_to <release folder name>: current -> it, previous -> what current was
    local old=""
    [ -L "$root$PREFIX/current" ] && old=$(readlink "$root$PREFIX/current")
    ln -sfn "releases/$1" "$root$PREFIX/.current.new"
    mv -T "$root$PREFIX/.current.new" "$root$PREFIX/current"
    if [ -n "$old" ] && [ "$old" != "releases/$1" ]; then
        ln -sfn "$old" "$root$PREFIX/.previous.new"
        mv -T "$root$PREFIX/.previous.new" "$root$PREFIX/previous"
    fi
}

restart_stack() {
    systemctl_ daemon-reload
    if [ "$start" = 1 ]; then
        systemctl_ restart remora.target
        # units that are not PartOf-restarted because they were stopped/failed come up too
        systemctl_ start remora.target
    fi
}

if [ "$mode" = uninstall ]; then
    systemctl_ disable --now remora.target || true
    systemctl_ stop "${units[@]/%/.service}" "${optional_units[@]/%/.service}" || true
    for u in "${units[@]}" "${optional_units[@]}"; do
        rm -f "$root$unitdir/$u.service"
        rm -f "$root$unitdir/$u.service.d/50-realtime.conf"
        rmdir "$root$unitdir/$u.service.d" 2>/dev/null || true
    done
    rm -f "$root$unitdir/remora.target" "$root/etc/sysusers.d/remora.conf" \
        "$root/etc/tmpfiles.d/remora.conf" "$root/usr/local/bin/remora"
    rm -rf -- "$root$PREFIX"
    if [ "$purge" = 1 ]; then
        rm -rf "$root/etc/remora" "$root/var/lib/remora"
        if live && id remora >/dev/null 2>&1; then userdel remora || true; fi
    fi
    systemctl_ daemon-reload
    say "removed remora$([ "$purge" = 1 ] && echo ', its configuration, flight logs and user')"
    exit 0
fi

if [ "$mode" = rollback ]; then
    [ -L "$root$PREFIX/previous" ] || die "no previous release to roll back to"
    prev=$(readlink "$root$PREFIX/previous")
    [ -d "$root$PREFIX/$prev" ] || die "previous release $prev is gone"
    switch_to "${prev#releases/}"
    restart_stack
    say "rolled back to ${prev#releases/} (current -> $prev)"
    exit 0
fi

# --- install / upgrade ---
version=$(cat "$here/VERSION")
arch=$(cat "$here/ARCH")
[ -n "$version" ] && [ -d "$here/bin" ] && [ -d "$here/wheels" ] || die "$here is not a remora bundle"
native=1
case "$(uname -m)" in aarch64|arm64) [ "$arch" = aarch64 ] || native=0 ;; *) [ "$arch" = "$(uname -m)" ] || native=0 ;; esac
if [ "$native" = 0 ] && live; then die "this bundle is for $arch, this machine is $(uname -m)"; fi

# 1. The release folder, built where it stays (venv scripts name their interpreter by absolute
#    path); the running release is untouched until `current` switches to it.
rel=$root$PREFIX/releases/$version
stage=$rel
rm -rf "$stage"
mkdir -p "$stage/bin"
install -m 0755 "$here"/bin/* "$stage/bin/"
cp "$here/VERSION" "$stage/VERSION"

# 2. The vision package's virtual environment, from the bundle's wheels only.
"$PYTHON" -m venv --without-pip "$stage/venv"
pip_whl=$(ls "$here"/wheels/pip-*.whl | head -1)
pyver=$("$PYTHON" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
# --isolated: no pip configuration or PIP_* variable of the machine takes part (wheels only)
pip=("$stage/venv/bin/python" "$pip_whl/pip" --isolated --disable-pip-version-check --no-cache-dir --quiet)
if [ "$native" = 1 ]; then
    "${pip[@]}" install --no-index --find-links "$here/wheels" remora-vision
else
    "${pip[@]}" install --no-index --find-links "$here/wheels" --only-binary=:all: \
        --platform manylinux_2_28_aarch64 --platform linux_aarch64 --implementation cp --python-version "$pyver" \
        --target "$stage/venv/lib/python$pyver/site-packages" remora-vision
fi

# 3. Validate the configuration the new release will run with before switching to it.
mkdir -p "$root/etc/remora"
if [ -e "$root/etc/remora/remora.toml" ]; then
    if ! cmp -s "$here/remora.toml" "$root/etc/remora/remora.toml"; then
        install -m 0644 "$here/remora.toml" "$root/etc/remora/remora.toml.new"
        say "kept /etc/remora/remora.toml; this release's defaults are in remora.toml.new"
    fi
else
    install -m 0644 "$here/remora.toml" "$root/etc/remora/remora.toml"
fi
if [ "$native" = 1 ]; then
    "$stage/bin/remora" check-config "$root/etc/remora/remora.toml" >/dev/null ||
        die "release $version refuses /etc/remora/remora.toml (above); nothing was switched"
fi

switch_to "$version"
# keep the current, the previous and nothing older
for d in "$root$PREFIX"/releases/*/; do
    d=$(basename "$d")
    [ "releases/$d" = "$(readlink "$root$PREFIX/current")" ] && continue
    [ -L "$root$PREFIX/previous" ] && [ "releases/$d" = "$(readlink "$root$PREFIX/previous")" ] && continue
    rm -rf -- "$root$PREFIX/releases/$d"
done
mkdir -p "$root/usr/local/bin"
ln -sfn "$PREFIX/current/bin/remora" "$root/usr/local/bin/remora"

# 4. Units, user, directories.
mkdir -p "$root$unitdir" "$root/etc/sysusers.d" "$root/etc/tmpfiles.d"
for u in "${units[@]}" "${optional_units[@]}"; do install -m 0644 "$here/systemd/$u.service" "$root$unitdir/"; done
install -m 0644 "$here/systemd/remora.target" "$root$unitdir/"
for u in "${realtime_units[@]}"; do
    if [ "$realtime" = 1 ]; then
        mkdir -p "$root$unitdir/$u.service.d"
        install -m 0644 "$here/systemd/realtime/$u.service.d/50-realtime.conf" "$root$unitdir/$u.service.d/"
    elif [ -e "$root$unitdir/$u.service.d/50-realtime.conf" ]; then
        say "kept the real-time drop-in of $u (remove $unitdir/$u.service.d/50-realtime.conf to drop it)"
    fi
done
install -m 0644 "$here/sysusers.d/remora.conf" "$root/etc/sysusers.d/remora.conf"
install -m 0644 "$here/tmpfiles.d/remora.conf" "$root/etc/tmpfiles.d/remora.conf"
mkdir -p "$root/var/lib/remora/flights" "$root/tmp/iceoryx2"
if live; then
    if command -v systemd-sysusers >/dev/null; then
        systemd-sysusers /etc/sysusers.d/remora.conf
    elif ! id remora >/dev/null 2>&1; then
        useradd --system --home-dir /var/lib/remora --shell /usr/sbin/nologin remora
    fi
    if command -v systemd-tmpfiles >/dev/null; then
        systemd-tmpfiles --create /etc/tmpfiles.d/remora.conf
    else
        chown remora:remora /var/lib/remora /var/lib/remora/flights /tmp/iceoryx2
        chmod 0770 /tmp/iceoryx2
    fi
fi

# 5. Enable and (re)start.
[ "$enable" = 1 ] && systemctl_ enable remora.target
restart_stack
say "installed remora $version into ${DESTDIR:-/} (current -> releases/$version)"
