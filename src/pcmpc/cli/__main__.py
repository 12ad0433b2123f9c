"""``python -m pcmpc.cli``: the ``pcmpc`` command."""

import sys

from . import main

sys.exit(main())
