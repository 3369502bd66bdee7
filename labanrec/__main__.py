"""``python -m labanrec`` runs the CLI."""

import sys

from labanrec.cli import main

sys.exit(main())
