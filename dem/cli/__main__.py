import sys

from dem.cli.main import main

sys.exit(main())
