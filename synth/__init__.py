"""Synthetic labelled scenes: rendered heads and hands moving as labelled."""
