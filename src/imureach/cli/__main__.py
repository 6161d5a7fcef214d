import sys

from imureach.cli import main

sys.exit(main())
