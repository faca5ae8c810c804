"""``python -m uwcalib ...``: the command line (as the ``uwcalib`` script)."""

import sys

from uwcalib.cli import main

sys.exit(main())
