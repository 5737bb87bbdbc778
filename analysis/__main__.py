"""``python -m analysis``: regenerate the report (see analysis/make_report.py)."""

from analysis.make_report import main

raise SystemExit(main())
