"""The test protocol: one QPainter routine for the PDF file and the printer.

    render_protocol(device, trial, project, info)       paint on a QPdfWriter or a QPrinter
    write_protocol_pdf(path, trial, project, info)       the PDF file, written atomically
    print_protocol(printer, trial, project, info)        for File → Print… (QPrintPreviewDialog)
    make_print_preview(parent, trial, project, info)     that dialog, wired to print_protocol
    write_protocol_cli(args)                             `heading-gui report`
    run_coverage(trial, project)                         the runs the verdict covers, those left out

The verdict is the worst run's, so a run that drops out of it can turn BAD into GOOD: a protocol is
only written when every run the project includes is in the result, and the runs the user left out
are listed on page 1 with the reason given (see ``run_coverage``).

The protocol is what is signed and filed, so the file is written to memory, then to a temporary file
in the target's folder, then renamed over the target: a failure never leaves half a protocol, and
the trial's own files (its inputs, its project) are never overwritten.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import asdict, dataclass, fields
from datetime import UTC, date, datetime
from pathlib import Path
from typing import Any

from .._version import __version__

PAGE_SIZES = ("A4", "Letter")
#: Page margins (left, top, right, bottom) in millimetres.
MARGINS_MM = (18.0, 12.0, 15.0, 12.0)
PDF_RESOLUTION = 1200

_APP: Any = None  # the QApplication created here for headless use; kept alive for the process


class ReportError(Exception):
    """The protocol cannot be written; the message says which file and why."""


@dataclass(frozen=True)
class ProtocolInfo:
    """What the protocol says beyond the trial: entered in the export dialog (and remembered).

    Empty fields fall back to the project: operator and organisation to its metadata, the date of
    issue to today.
    """

    protocol_number: str = ""
    operator: str = ""
    remarks: str = ""
    date_of_issue: str = ""
    checked_by: str = ""
    approved_by: str = ""
    organisation: str = ""
    #: The trial's own (saved in its metadata): empty falls back to the project's.
    conditions: str = ""
    sigma_ref_basis: str = ""

    def to_dict(self) -> dict[str, str]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ProtocolInfo:
        """Tolerant of unknown or missing keys: it reads values the window remembered earlier."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: str(v) for k, v in (d or {}).items() if k in names and v is not None})


@dataclass(frozen=True)
class Coverage:
    """Which of the project's runs the trial's verdict covers."""

    analysed: int  # runs in the result
    total: int  # runs of the project (with any analysed run the project does not list)
    left_out: tuple[tuple[str, str], ...] = ()  # (name, reason) of each run the user left out

    @property
    def partial(self) -> bool:
        return self.analysed < self.total


NO_REASON = "no reason recorded"


def left_out_text(left_out: Any) -> str:
    """ "run2 (reason: …), run4 (no reason recorded)" for the runs left out by the user."""
    return ", ".join(f"{name} ({f'reason: {reason}' if reason else NO_REASON})" for name, reason in left_out)


def run_coverage(trial: Any, project: Any) -> Coverage:
    """The runs of the result against the project's: ReportError when they disagree.

    A run the project includes but the result lacks (its input could not be used: changed,
    missing, unreadable) must never vanish from the verdict without a word; nor may the result
    hold a run the project leaves out (results from before the run was left out). A project
    without runs (metadata only) checks nothing.
    """
    analysed = [r.name for r in getattr(trial, "runs", ())]
    entries = list(getattr(project, "runs", None) or [])
    if not entries:
        return Coverage(len(analysed), len(analysed))
    names = set(analysed)
    missing = [e.name for e in entries if e.include and e.name not in names]
    if missing:
        runs = ", ".join(missing)
        raise ReportError(
            f"the trial includes {runs}, but the results do not (the input could not be used): "
            "re-link the input file or leave the run out of the trial with a reason, then write the "
            "protocol again"
        )
    stale = [e.name for e in entries if not e.include and e.name in names]
    if stale:
        raise ReportError(
            f"the results include {', '.join(stale)}, which the trial leaves out: let the analysis "
            "finish (or correct the settings), then write the protocol again"
        )
    left_out = tuple((e.name, (e.left_out_reason or "").strip()) for e in entries if not e.include)
    total = len({e.name for e in entries} | names)
    return Coverage(len(analysed), total, left_out)


def ensure_app() -> Any:
    """The running QApplication, or a new one (offscreen on a Linux box without a display)."""
    global _APP
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is None:
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
        app = QApplication([sys.argv[0] if sys.argv and sys.argv[0] else "heading-gui"])
        _APP = app
    elif not isinstance(app, QApplication):
        # pyqtgraph's plot items are widgets; a bare QGuiApplication cannot host them.
        raise ReportError("the protocol's plots need a QApplication, but a QGuiApplication is running")
    return app


def _resolve_text(project: Any, info: ProtocolInfo | None) -> Any:
    from .content import ProtocolText

    info = info or ProtocolInfo()
    meta = getattr(project, "meta", None)
    return ProtocolText(
        # The trial's own number (its metadata) when none is given: the command line's report too.
        protocol_number=info.protocol_number.strip() or (getattr(meta, "protocol_number", "") or ""),
        operator=info.operator.strip() or (getattr(meta, "operator", "") or ""),
        organisation=info.organisation.strip() or (getattr(meta, "organisation", "") or ""),
        remarks=info.remarks.strip(),
        trial_remarks=(getattr(meta, "remarks", "") or "").strip(),
        date_of_issue=info.date_of_issue.strip() or date.today().isoformat(),
        checked_by=info.checked_by.strip(),
        approved_by=info.approved_by.strip(),
        conditions=info.conditions.strip() or (getattr(meta, "conditions", "") or "").strip(),
        sigma_ref_basis=info.sigma_ref_basis.strip() or (getattr(meta, "sigma_ref_basis", "") or "").strip(),
        generated_utc=datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
    )


def render_protocol(device: Any, trial: Any, project: Any = None, info: ProtocolInfo | None = None) -> int:
    """Paint the whole protocol on a paged device (QPdfWriter or QPrinter); return the page count.

    The device's page layout (size, margins) is used as it is: the body is its paint rectangle.
    """
    from PySide6.QtCore import QThread
    from PySide6.QtGui import QPainter

    from .content import Builder
    from .layout import Context, Fonts, paginate, paint_pages
    from .plots import PlotRenderer

    if not getattr(trial, "runs", None):
        raise ReportError("the trial has no analysed runs: nothing to report")
    run_coverage(trial, project)  # before anything is painted
    from ..analysis.noise import attach_noise

    attach_noise(trial)  # the runs' noise by time scale, unless the window made it already
    app = ensure_app()
    if QThread.currentThread() != app.thread():
        # The plots are pyqtgraph widgets, which Qt allows only in the GUI thread.
        raise ReportError("the protocol must be rendered in the GUI thread")
    painter = QPainter()
    if not painter.begin(device):
        raise ReportError("cannot paint on the output device (is the printer or the file available?)")
    renderer = None
    try:
        ctx = Context(device, painter, Fonts.choose())
        if ctx.body_h < ctx.mm(100) or ctx.body_w < ctx.mm(100):
            raise ReportError("the printable area is too small for the protocol (at least 100 mm × 100 mm)")
        renderer = PlotRenderer(ctx.dpi, ctx.fonts.sans)
        from .parts import PartsBuilder, needs_parts

        if needs_parts(trial):  # several sensors under test, or the N-cornered hat: one part each
            builder = PartsBuilder(ctx, trial, project, _resolve_text(project, info), renderer)
        else:
            one = trial.sensors[0].result if hasattr(trial, "sensors") else trial
            builder = Builder(ctx, one, project, _resolve_text(project, info), renderer)
        blocks = builder.build()
        pages = paginate(ctx, blocks)  # pass 1: measure and place; the page count is then known
        paint_pages(ctx, pages, builder.frame())  # pass 2: paint, with "Page X of Y"
        return len(pages)
    finally:
        painter.end()
        if renderer is not None:
            renderer.close()


def _page_layout(page_size: str) -> Any:
    from PySide6.QtCore import QMarginsF
    from PySide6.QtGui import QPageLayout, QPageSize

    ids = {"A4": QPageSize.PageSizeId.A4, "LETTER": QPageSize.PageSizeId.Letter}
    key = str(page_size).strip().upper()
    if key not in ids:
        raise ReportError(f"unknown page size {page_size!r}: choose {' or '.join(PAGE_SIZES)}")
    left, top, right, bottom = MARGINS_MM
    return QPageLayout(
        QPageSize(ids[key]),
        QPageLayout.Orientation.Portrait,
        QMarginsF(left, top, right, bottom),
        QPageLayout.Unit.Millimeter,
    )


def setup_printer(printer: Any, page_size: str = "A4") -> None:
    """Give a QPrinter the protocol's page size and margins (before opening the preview dialog)."""
    printer.setPageLayout(_page_layout(page_size))


def print_protocol(printer: Any, trial: Any, project: Any = None, info: ProtocolInfo | None = None) -> int:
    """For QPrintPreviewDialog.paintRequested: the same routine as the PDF, on the user's printer."""
    return render_protocol(printer, trial, project, info)


def make_print_preview(
    parent: Any, trial: Any, project: Any = None, info: ProtocolInfo | None = None, page_size: str = "A4"
) -> Any:
    """A QPrintPreviewDialog for File → Print…, painting through print_protocol (not yet shown).

    Qt swallows exceptions raised in the paintRequested slot, so the last one is kept on the
    dialog as ``protocol_error`` for the caller to show after exec().
    """
    from PySide6.QtPrintSupport import QPrinter, QPrintPreviewDialog

    ensure_app()
    printer = QPrinter(QPrinter.PrinterMode.HighResolution)
    setup_printer(printer, page_size)
    title = getattr(getattr(project, "meta", None), "title", "") or "heading sensor intercomparison"
    printer.setDocName(f"Test protocol {(info.protocol_number if info else '') or ''} — {title}")
    dialog = QPrintPreviewDialog(printer, parent)
    dialog.setWindowTitle("Print the test protocol")
    dialog.protocol_error = None
    dialog._printer = printer  # the dialog does not own the printer; keep it alive with it

    def paint(p: Any) -> None:
        try:
            print_protocol(p, trial, project, info)
            dialog.protocol_error = None
        except Exception as e:  # reported through the dialog, see the docstring
            dialog.protocol_error = e

    dialog.paintRequested.connect(paint)
    return dialog


def protocol_pdf_bytes(
    trial: Any, project: Any = None, info: ProtocolInfo | None = None, page_size: str = "A4"
) -> tuple[bytes, int]:
    """The PDF in memory and its page count."""
    from PySide6.QtCore import QBuffer, QIODevice
    from PySide6.QtGui import QPagedPaintDevice, QPdfWriter

    layout = _page_layout(page_size)
    ensure_app()
    buf = QBuffer()
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    writer = QPdfWriter(buf)
    writer.setResolution(PDF_RESOLUTION)
    writer.setPageLayout(layout)
    writer.setPdfVersion(QPagedPaintDevice.PdfVersion.PdfVersion_1_6)
    number = (info.protocol_number if info else "") or ""
    title = getattr(getattr(project, "meta", None), "title", "") or "heading sensor intercomparison"
    writer.setTitle(f"Test protocol {number} — {title}".replace("  ", " "))
    writer.setCreator(f"heading-gui {__version__}")
    pages = render_protocol(writer, trial, project, info)
    del writer  # finishes the PDF into the buffer
    buf.close()
    return bytes(buf.data()), pages


def input_paths(trial: Any, project: Any) -> list[Path]:
    """Every file the trial was made from: the project file and each run's inputs."""
    paths: list[Path] = []
    if project is not None and getattr(project, "path", None) is not None:
        paths.append(Path(project.path))
        for entry in getattr(project, "runs", []):
            paths += [Path(project.resolve(f)) for f in entry.files]
    for run in getattr(trial, "runs", ()):
        for f in (run.source or {}).get("files") or []:
            if isinstance(f, dict) and f.get("path"):
                paths.append(Path(str(f["path"])))
    return paths


def check_target(path: str | os.PathLike[str], trial: Any = None, project: Any = None) -> Path:
    """The target as a Path if a protocol may be written there; ReportError saying why not."""
    from ..atomic import TargetError, check_writable, refuse_inputs

    target = Path(path)
    if not str(path).strip():
        raise ReportError("no output file given")
    if target.is_dir():
        raise ReportError(f"{target}: is a folder; give the name of the PDF file to write")
    try:
        refuse_inputs(target, input_paths(trial, project))
        check_writable(target)
    except TargetError as e:
        raise ReportError(str(e)) from None
    return target


def write_protocol_pdf(
    path: str | os.PathLike[str],
    trial: Any,
    project: Any = None,
    info: ProtocolInfo | None = None,
    page_size: str = "A4",
) -> Path:
    """Write the protocol as a PDF, atomically (temporary file in the same folder, then os.replace)."""
    from ..atomic import atomic_writer

    target = check_target(path, trial, project)
    data, _pages = protocol_pdf_bytes(trial, project, info, page_size)
    if not data.startswith(b"%PDF"):
        raise ReportError(f"{target}: the PDF could not be produced")
    try:
        with atomic_writer(target, "wb") as fh:
            fh.write(data)
    except OSError as e:
        raise ReportError(str(e)) from None
    return target


def _analysis(project: Any) -> Any:
    """The project's result as `heading-gui analyze` finds it (trial.analyze_project): one TrialResult
    for one sensor under test (as ever), else each sensor's own (trial.TrialAnalysis), with the
    N-cornered hat when the project has three or more sensors."""
    from ..trial import analyze_project

    analysis = analyze_project(project)
    if len(analysis.sensors) == 1 and analysis.hat is None:
        return analysis.sensors[0].result
    return analysis


#: The protocol's fields `heading-gui report` takes as options (--protocol-number, --checked-by, …;
#: --date is date_of_issue): those of the window's protocol dialog.
CLI_FIELDS = tuple(f.name for f in fields(ProtocolInfo))


def _imo_overrides(args: argparse.Namespace, project: Any) -> Any:
    """The project's settings with ``--imo-a424`` and ``--latitude`` over them (the file is not
    changed); without a latitude anywhere else, the trial's own (its metadata) is used."""
    changes: dict[str, Any] = {}
    if getattr(args, "latitude", None) is not None:
        changes["latitude"] = args.latitude
    if getattr(args, "imo_a424", None):
        changes["imo_a424"] = True
        if (
            "latitude" not in changes
            and project.settings.latitude is None
            and project.meta.latitude is not None
        ):
            changes["latitude"] = project.meta.latitude
    if not changes:
        return project.settings
    from ..analysis.settings import SettingsError

    try:
        return project.settings.with_changes(**changes)
    except SettingsError as e:
        raise ReportError(f"--{e.field.replace('_', '-')}: {e.problem}") from None


def write_protocol_cli(args: argparse.Namespace) -> int:
    """`heading-gui report PROJECT -o OUT.pdf [--protocol-number N] [--operator NAME] [--page-size SIZE]`
    and the other fields of ProtocolInfo (--organisation, --checked-by, --approved-by, --remarks,
    --date, --conditions, --sigma-ref-basis); an empty one falls back to the project, as in the window.

    A protocol that cannot be written is exit status 2 with one line on stderr; errors in the project
    or its data (HeadingImportError, AnalysisError, SettingsError) are left to the CLI's handler.
    """
    try:
        # Before Qt starts: a headless report never needs a display, even when DISPLAY is set but dead.
        if sys.platform.startswith("linux"):
            os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
        from ..io.project import load_project

        project = load_project(args.project)
        check_target(args.output, None, project)  # fail fast, before the data are read
        if project.settings is None:
            raise ReportError(
                f"{args.project}: the project has no norms and settings; set them in the window first"
            )
        project.settings = _imo_overrides(args, project)
        if not any(entry.include for entry in project.runs):
            raise ReportError(f"{args.project}: no runs are included in the trial")
        trial = _analysis(project)
        info = ProtocolInfo(
            **{name: getattr(args, name, None) or "" for name in CLI_FIELDS},
        )
        out = write_protocol_pdf(
            args.output, trial, project, info, page_size=getattr(args, "page_size", "A4")
        )
    except ReportError as e:
        from ..messages import one_line

        print(f"heading-gui: error: {one_line(str(e))}", file=sys.stderr)
        return 2
    cov = run_coverage(trial, project)
    runs = f"{cov.analysed} of {cov.total} runs" if cov.partial else f"{len(trial.runs)} runs"
    if hasattr(trial, "sensors"):  # a verdict per sensor under test, never one pooled over them
        verdicts = "verdicts " + ", ".join(f"{x.sensor.name} {x.result.verdict.label}" for x in trial.sensors)
    else:
        verdicts = f"overall verdict {trial.verdict.label}"
    print(f"wrote {out} ({verdicts}, {runs})")
    if cov.left_out:
        print(f"left out by the user: {left_out_text(cov.left_out)}")
    return 0
