"""`python -m launch.<name>` in a clone: the same commands as the installed `sfagents-*`
scripts, whose code is sfagents/launch/<name>.py (`shim.run`)."""
