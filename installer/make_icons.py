"""Render the app icon from its SVG source to the sizes each platform needs.

    uv run python installer/make_icons.py

Writes, next to the sources in resources/icons/:

    heading-gui-{16,32,48,64,128,256}.png   the hicolor sizes (Linux menus, the window icon)
    heading-gui.png                          256 px (desktop entry, README)
    heading-gui.ico                          16-256 px in one file (Windows: the .exe, Inno Setup,
                                             the .hgtrial file type)

Sizes up to 32 px are drawn from heading-gui-small.svg, a simplified drawing (no rose, no minor
ticks, thicker strokes) that stays legible at 16 px; larger sizes from heading-gui.svg. Only Qt is
used (QSvgRenderer), so no other tool is needed. The generated files are committed: the spec and
the build scripts use them as they are.
"""

from __future__ import annotations

import io
import os
import struct
import sys
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6.QtCore import QBuffer, QByteArray, QIODevice, Qt
from PySide6.QtGui import QGuiApplication, QImage, QPainter
from PySide6.QtSvg import QSvgRenderer

ICONS = Path(__file__).resolve().parent.parent / "resources" / "icons"
SIZES = (16, 32, 48, 64, 128, 256)
SMALL_MAX = 32


def render(svg: Path, size: int) -> QImage:
    renderer = QSvgRenderer(str(svg))
    if not renderer.isValid():
        raise ValueError(f"{svg}: not a valid SVG")
    img = QImage(size, size, QImage.Format.Format_ARGB32)
    img.fill(Qt.GlobalColor.transparent)
    p = QPainter(img)
    p.setRenderHint(QPainter.RenderHint.Antialiasing)
    p.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform)
    renderer.render(p)
    p.end()
    return img


def png_bytes(img: QImage) -> bytes:
    data = QByteArray()
    buf = QBuffer(data)
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    if not img.save(buf, "PNG"):
        raise OSError("PNG encoding failed")
    buf.close()
    return bytes(data.data())


def ico_bytes(pngs: dict[int, bytes]) -> bytes:
    """A Windows .ico holding PNG-compressed images (supported since Windows Vista)."""
    sizes = sorted(pngs)
    out = io.BytesIO()
    out.write(struct.pack("<HHH", 0, 1, len(sizes)))
    offset = 6 + 16 * len(sizes)
    for s in sizes:
        data = pngs[s]
        dim = 0 if s >= 256 else s  # 0 means 256
        out.write(struct.pack("<BBBBHHII", dim, dim, 0, 0, 1, 32, len(data), offset))
        offset += len(data)
    for s in sizes:
        out.write(pngs[s])
    return out.getvalue()


def main() -> int:
    QGuiApplication.instance() or QGuiApplication(sys.argv[:1])
    big, small = ICONS / "heading-gui.svg", ICONS / "heading-gui-small.svg"
    pngs: dict[int, bytes] = {}
    for size in SIZES:
        src = small if size <= SMALL_MAX and small.is_file() else big
        pngs[size] = png_bytes(render(src, size))
        path = ICONS / f"heading-gui-{size}.png"
        path.write_bytes(pngs[size])
        print(f"{path.name}: {size} px from {src.name}, {len(pngs[size])} bytes")
    (ICONS / "heading-gui.png").write_bytes(pngs[256])
    ico = ico_bytes(pngs)
    (ICONS / "heading-gui.ico").write_bytes(ico)
    print(f"heading-gui.png (256 px), heading-gui.ico ({', '.join(map(str, SIZES))} px, {len(ico)} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
