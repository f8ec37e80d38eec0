import sys

from pilotbdft.cli import main

sys.exit(main())
