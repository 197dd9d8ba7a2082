"""``python -m jaxdpi`` (same as the ``jaxdpi`` command)."""

import sys

from jaxdpi.cli.main import main

sys.exit(main())
