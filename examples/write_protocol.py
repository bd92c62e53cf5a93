"""Write the test protocol (PDF) of a trial project, with the fields of the window's protocol dialog.

    uv run python examples/write_protocol.py [TRIAL.hgtrial] [-o PROTOCOL.pdf]

Without a project it writes the demo data (`heading-gui demo-data`) into a new temporary folder and
writes the protocol of its demo trial there. The same as

    heading-gui report TRIAL.hgtrial -o PROTOCOL.pdf --protocol-number … --conditions … …

through the Python API: load the project, analyse it with its saved settings, write the PDF
(atomically; the project and its run files are never written). Needs no display.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from heading_gui.cli import main as heading_gui
from heading_gui.io.model import HeadingImportError
from heading_gui.io.project import load_project
from heading_gui.report.protocol import ProtocolInfo, ReportError, write_protocol_pdf
from heading_gui.trial import analyze_project

INFO = ProtocolInfo(
    protocol_number="HG-2024-017",
    operator="A. Operator",
    organisation="Test House Ltd",
    checked_by="B. Checker",
    approved_by="C. Approver",
    date_of_issue="2024-05-02",
    conditions="sea state 3, 12 kn",
    sigma_ref_basis="calibration certificate No. 17",
    remarks="Written by examples/write_protocol.py.",
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("project", nargs="?", help="trial project (default: the demo trial)")
    parser.add_argument("-o", "--output", help="PDF to write (default: beside the project)")
    args = parser.parse_args(argv)
    if args.project is None:
        folder = Path(tempfile.mkdtemp(prefix="heading-gui-protocol-"))
        if heading_gui(["demo-data", str(folder)]) != 0:
            return 1
        path = folder / "demo.hgtrial"
    else:
        path = Path(args.project)
    out = Path(args.output) if args.output else path.with_name(f"protocol {INFO.protocol_number}.pdf")
    try:
        project = load_project(path)
        analysis = analyze_project(project)
        # One sensor under test without the hat: its own result, as `heading-gui report` prints it.
        one = len(analysis.sensors) == 1 and analysis.hat is None
        write_protocol_pdf(
            out, analysis.sensors[0].result if one else analysis, project, INFO, page_size="A4"
        )
    except (HeadingImportError, ReportError, ValueError, OSError) as e:  # bad input: said in one line
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out} (overall verdict {analysis.verdict.label}, {len(analysis.runs)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
