import sys

from sitl_plant.cli import main

sys.exit(main())
