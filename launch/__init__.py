"""`python -m launch.<name>` in a clone: the same commands as the installed `sfagents-*`
scripts, whose code is sfagents/launch/<name>.py (each module here runs it with runpy)."""
