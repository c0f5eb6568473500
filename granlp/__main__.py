"""``python -m granlp ARGS``: the same as the ``granlp ARGS`` command line."""

import sys

from .cli import main

sys.exit(main())
