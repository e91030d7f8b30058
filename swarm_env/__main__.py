import sys

from swarm_env.cli import main  # Ctrl-C before main() starts: swarm_env/__init__ makes it one line and code 130

sys.exit(main())
