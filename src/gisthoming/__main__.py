"""``python -m gisthoming`` runs the command line."""

from gisthoming.cli import main

raise SystemExit(main())
