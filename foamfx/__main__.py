import sys

from foamfx.cli import main

sys.exit(main())
