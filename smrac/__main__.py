"""``python -m smrac``: the library's command line (run, certify, bench)."""

from smrac.cli import main

raise SystemExit(main())
