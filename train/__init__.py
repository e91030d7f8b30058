"""Shared-parameter PPO over the batched core (stable-baselines3)."""
