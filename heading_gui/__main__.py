from heading_gui.cli import main

raise SystemExit(main())
