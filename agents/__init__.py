"""Learned policies: checkpoints with their metadata, exposed through the Policy protocol."""
