"""`python -m glider_adcp_nav.cli`: the same as the `glider-adcp-nav` command."""

import sys

from . import main

sys.exit(main())
