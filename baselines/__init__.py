"""Scripted policies: the paper's algorithms and reference controllers, batched, with SB3's predict()."""
