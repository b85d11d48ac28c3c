"""``python -m demonet``: the same as the ``demonet`` command."""

import sys

from demonet.cli import main

sys.exit(main())
