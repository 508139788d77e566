import sys

from foamfx.cli.main import main

sys.exit(main())
