"""The TensorDict keys every TorchRL view of the env shares (``torchrl_env`` and ``SwarmTorchEnv``); no torch here,
so that ``swarm_env.integrations.torchrl`` imports without it."""

MASK_KEY = ("robot", "mask")
"""The boolean (..., n_slots) entry that is True for the robots that were live: give it to a TorchRL loss as
``loss.loss_mask_key``."""
GROUP = "robot"
"""TorchRL's group of every robot (PettingZooWrapper groups agents ``robot_<i>`` by their prefix)."""
