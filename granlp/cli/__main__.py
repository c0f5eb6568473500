"""``python -m granlp.cli ARGS``: the same as ``granlp ARGS``."""

import sys

from . import main

sys.exit(main())
