"""``python -m imfurn.cli``."""

import sys

from imfurn.cli import main

sys.exit(main())
