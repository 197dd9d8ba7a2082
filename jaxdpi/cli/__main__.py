"""``python -m jaxdpi.cli`` (same as ``jaxdpi``)."""

import sys

from jaxdpi.cli.main import main

sys.exit(main())
