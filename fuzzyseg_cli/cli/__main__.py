"""``python -m fuzzyseg_cli.cli``: the ``fuzzyseg`` command."""

import sys

from . import main

sys.exit(main())
