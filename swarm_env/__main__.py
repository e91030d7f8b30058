import sys

try:
    from swarm_env.cli import main
except KeyboardInterrupt:  # Ctrl-C while the command is still importing: the same one line as during a run
    print("swarm-env: error: interrupted; the previous output files were left as they were", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
