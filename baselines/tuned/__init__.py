"""Tuned parameters of the consensus rules, one JSON file per suite (read by ``swarm_env.baselines.consensus``)."""
