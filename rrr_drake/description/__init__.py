"""The description layer: mechanisms (chains, links, platform, drives) and trajectories."""
