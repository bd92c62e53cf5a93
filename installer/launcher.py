"""Entry point of the bundled application (PyInstaller runs this file)."""

from heading_gui.cli import main

raise SystemExit(main())
