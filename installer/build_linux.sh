#!/usr/bin/env bash
# Build the Linux bundle of heading-gui and pack it for users:
#
#   installer/build_linux.sh [--out DIR] [--work DIR] [--no-tar]
#
# DIR/heading-gui/                                   the bundle (one folder, runs without Python)
# DIR/heading-gui-VERSION-linux-ARCH.tar.gz          what users download
#
# Defaults: --out dist, --work build/pyinstaller (both ignored by git). The bundle is built with
# the project's environment (`uv run`; set PYTHON=/path/to/python to use another one that has the
# dev dependencies). Needs tar, gzip, ldd and objdump (binutils; PyInstaller needs it on Linux).
# The bundle requires the glibc of the build machine (printed at the end): build on the oldest
# distribution to support.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
out=$root/dist
work=$root/build/pyinstaller
make_tar=1
while [ $# -gt 0 ]; do
    case "$1" in
        --out) out=$(mkdir -p "$2" && cd "$2" && pwd); shift 2 ;;
        --work) work=$2; shift 2 ;;
        --no-tar) make_tar=0; shift ;;
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
        *) echo "build_linux.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    esac
done
[ "$(uname -s)" = Linux ] || { echo "build_linux.sh: builds on Linux only" >&2; exit 2; }
for tool in tar gzip ldd objdump; do
    command -v "$tool" >/dev/null || { echo "build_linux.sh: $tool is missing (objdump: binutils)" >&2; exit 2; }
done

if [ -n "${PYTHON:-}" ]; then
    run=("$PYTHON")
else
    run=(uv run --project "$root" python)
fi
cd "$root"
version=$("${run[@]}" -c 'from heading_gui._version import __version__; print(__version__)')
arch=$(uname -m)

# Libraries the Qt xcb (X11) plugin needs are bundled only if the build machine has them.
qxcb=$("${run[@]}" -c 'import pathlib, PySide6; print(pathlib.Path(PySide6.__file__).parent / "Qt/plugins/platforms/libqxcb.so")')
if [ -f "$qxcb" ] && missing=$(ldd "$qxcb" 2>/dev/null | awk '/not found/ {print $1}') && [ -n "$missing" ]; then
    echo "build_linux.sh: WARNING: not on this machine, so not bundled: $(echo $missing)." >&2
    echo "  The bundle then needs them on the user's machine; on Debian/Ubuntu install e.g." >&2
    echo "  libxcb-icccm4 libxcb-keysyms1 libxcb-cursor0 libxcb-image0 libxcb-render-util0 libxkbcommon-x11-0" >&2
fi

echo "== heading-gui $version: PyInstaller"
start=$(date +%s)
"${run[@]}" -m PyInstaller --noconfirm --clean --log-level WARN \
    --distpath "$out" --workpath "$work" "$root/installer/heading-gui.spec"
built=$(date +%s)
bundle=$out/heading-gui

# The desktop integration and a short read-me travel with the bundle.
cp installer/heading-gui.desktop installer/heading-gui-mime.xml installer/install-desktop-entry.sh "$bundle/"
chmod 755 "$bundle/install-desktop-entry.sh"
cp resources/icons/heading-gui.png "$bundle/heading-gui.png"
glibc=$(find "$bundle" -type f \( -name '*.so*' -o -name heading-gui \) -exec objdump -T {} + 2>/dev/null |
    grep -o 'GLIBC_[0-9.]*' | sort -uV | tail -1 | sed 's/GLIBC_//') || glibc=unknown
sed -e "s/@VERSION@/$version/g" -e "s/@ARCH@/$arch/g" -e "s/@GLIBC@/$glibc/g" \
    installer/README-linux.txt >"$bundle/README.txt"
# The user guide README.txt points to, with the pictures its links name (resources/docs/).
cp README.md "$bundle/README.md"
mkdir -p "$bundle/resources/docs"
cp resources/docs/*.png "$bundle/resources/docs/"

# The bundle must start: a broken one is never packed.
got=$("$bundle/heading-gui" --version)
if [ "$got" != "heading-gui $version" ]; then
    echo "build_linux.sh: the bundle says '$got', expected 'heading-gui $version'" >&2
    exit 1
fi

size=$(du -sb "$bundle" | cut -f1)
echo "== bundle: $bundle ($((size / 1000000)) MB unpacked, built in $((built - start)) s, needs glibc >= $glibc)"
if [ "$make_tar" = 1 ]; then
    tarball=$out/heading-gui-$version-linux-$arch.tar.gz
    tar --owner=0 --group=0 --numeric-owner --sort=name -C "$out" -cf - heading-gui | gzip -6 >"$tarball.tmp"
    mv "$tarball.tmp" "$tarball"
    echo "== archive: $tarball ($(( $(stat -c %s "$tarball") / 1000000 )) MB), packed in $(( $(date +%s) - built )) s"
fi
