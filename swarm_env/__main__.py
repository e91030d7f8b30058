import sys

from swarm_env.cli import main

sys.exit(main())
