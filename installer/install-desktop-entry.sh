#!/bin/sh
# Put heading-gui in the application menu of the current user (no root needed): a desktop entry
# that starts the heading-gui in THIS folder, the icon in all sizes, and the .hgtrial file type
# (double-click a trial project to open it).
#
#   ./install-desktop-entry.sh              add (again, after moving the folder)
#   ./install-desktop-entry.sh --uninstall  remove them (the folder itself you delete by hand)
set -eu

here=$(cd "$(dirname "$0")" && pwd)
data=${XDG_DATA_HOME:-$HOME/.local/share}
apps=$data/applications
desktop=$apps/heading-gui.desktop
mime=$data/mime/packages/heading-gui.xml
sizes="16 32 48 64 128 256"

refresh() {
    command -v update-desktop-database >/dev/null 2>&1 && update-desktop-database -q "$apps" 2>/dev/null || true
    command -v update-mime-database >/dev/null 2>&1 && update-mime-database "$data/mime" >/dev/null 2>&1 || true
    command -v gtk-update-icon-cache >/dev/null 2>&1 &&
        gtk-update-icon-cache -q -t -f "$data/icons/hicolor" >/dev/null 2>&1 || true
}

if [ "${1:-}" = "--uninstall" ]; then
    rm -f "$desktop" "$mime"
    for s in $sizes; do rm -f "$data/icons/hicolor/${s}x$s/apps/heading-gui.png"; done
    refresh
    echo "heading-gui removed from the menu (the folder $here is still there)."
    exit 0
fi

if [ ! -x "$here/heading-gui" ]; then
    echo "install-desktop-entry.sh: $here/heading-gui not found; run this script from the unpacked folder" >&2
    exit 1
fi

# Exec needs an absolute path, quoted as the desktop entry specification wants.
exe=$(printf '%s' "$here/heading-gui" | sed 's/[\\"`$]/\\&/g')
mkdir -p "$apps" "$data/mime/packages"
sed -e "s|^Exec=.*|Exec=\"$exe\" %F|" -e "s|^TryExec=.*|TryExec=$here/heading-gui|" \
    "$here/heading-gui.desktop" >"$desktop.tmp"
mv "$desktop.tmp" "$desktop"
chmod 644 "$desktop"
cp "$here/heading-gui-mime.xml" "$mime"
icons=$here/_internal/resources/icons
for s in $sizes; do
    if [ -f "$icons/heading-gui-$s.png" ]; then
        mkdir -p "$data/icons/hicolor/${s}x$s/apps"
        cp "$icons/heading-gui-$s.png" "$data/icons/hicolor/${s}x$s/apps/heading-gui.png"
    fi
done
refresh
command -v xdg-mime >/dev/null 2>&1 &&
    xdg-mime default heading-gui.desktop application/x-heading-gui-trial 2>/dev/null || true
echo "heading-gui is in the application menu now (under Science), started from $here."
echo "Run this script again if you move the folder; --uninstall removes the entry."
