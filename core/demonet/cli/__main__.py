"""``python -m demonet.cli``: the same as the ``demonet`` command."""

import sys

from demonet.cli import main

sys.exit(main())
