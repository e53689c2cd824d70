"""Agents, each an `sfagents.types.Agent` of pure functions, built by name from a config."""
