#!/bin/sh
# Installs the onboard system: the binaries, the systemd units (bridge, controller, recorder,
# ros2-gateway), the scenario (the deploy profile) and an environment file per robot.
#
#   deploy/install.sh [--prefix DIR] [--destdir DIR] [--robot ID] [--no-build] [--from DIR]
#
# --prefix   where the binaries go, as the units name them (default /usr/local: DIR/bin)
# --destdir  a staging root prepended to every path (packaging, tests); also $DESTDIR
# --robot    also install /etc/pioneer/ID.env from the example, unless it exists
# --no-build install what target/release holds (default: cargo build --release first)
# --from     install the binaries of this folder instead (implies --no-build)
#
# Configuration is never overwritten: an existing /etc/pioneer/scenario.toml or ID.env stays,
# the new version is put beside it as .new. Run as root for a real install; then
#   useradd --system --user-group --groups dialout pioneer
#   systemctl daemon-reload && systemctl enable --now pioneer-controller@ID pioneer-recorder@ID
#   (and pioneer-ros2-gateway@ID to see the robot from ROS 2)
set -eu

prefix=/usr/local
destdir=${DESTDIR:-}
robot=
build=1
from=
while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) prefix=${2:?--prefix needs a directory}; shift 2 ;;
        --destdir) destdir=${2:?--destdir needs a directory}; shift 2 ;;
        --robot) robot=${2:?--robot needs an id}; shift 2 ;;
        --no-build) build=0; shift ;;
        --from) from=${2:?--from needs a directory}; build=0; shift 2 ;;
        # the comment block at the top, whole
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
        *) echo "install.sh: error: unknown argument \`$1\` (see --help)" >&2; exit 2 ;;
    esac
done
case "$prefix" in
    /*) ;;
    *) echo "install.sh: error: --prefix $prefix: must be an absolute path" >&2; exit 2 ;;
esac
case "$robot" in
    *[!A-Za-z0-9_-]*) echo "install.sh: error: --robot $robot: use ASCII letters, digits, '-' or '_'" >&2; exit 2 ;;
esac

here=$(cd "$(dirname "$0")/.." && pwd)
if [ "$build" = 1 ]; then
    (cd "$here" && cargo build --release --quiet)
fi
from=${from:-$here/target/release}
bins="bridge-serial controller recorder robot-system mission replay export viewer ros2-gateway plant-sim sim-system arcos experiment identify"
for b in $bins; do
    if [ ! -x "$from/$b" ]; then
        echo "install.sh: error: $from/$b is missing (build first: cargo build --release)" >&2
        exit 2
    fi
done

bindir="$destdir$prefix/bin"
etc="$destdir/etc/pioneer"
units="$destdir/etc/systemd/system"
install -d -m 755 "$bindir" "$etc" "$units"
for b in $bins; do
    install -m 755 "$from/$b" "$bindir/$b"
done
# the units run the binaries where --prefix puts them
for u in bridge controller recorder ros2-gateway; do
    sed "s|/usr/local/bin/|$prefix/bin/|g" "$here/deploy/pioneer-$u@.service" > "$units/pioneer-$u@.service.tmp"
    chmod 644 "$units/pioneer-$u@.service.tmp"
    mv "$units/pioneer-$u@.service.tmp" "$units/pioneer-$u@.service"
done

# configuration: kept when present, the new one beside it
keep() { # keep SRC DEST
    if [ -e "$2" ] && ! cmp -s "$1" "$2"; then
        install -m 644 "$1" "$2.new"
        echo "install.sh: kept $2 (the new version is $2.new)"
    else
        install -m 644 "$1" "$2"
    fi
}
# the deploy profile: idle at start, missions tracked to the centimetre
keep "$here/scenarios/deploy.toml" "$etc/scenario.toml"
install -m 644 "$here/deploy/pioneer.env.example" "$etc/pioneer.env.example"
if [ -n "$robot" ]; then
    keep "$here/deploy/pioneer.env.example" "$etc/$robot.env"
fi
echo "install.sh: installed into ${destdir:-/} (binaries in $prefix/bin, units in /etc/systemd/system, configuration in /etc/pioneer)"
