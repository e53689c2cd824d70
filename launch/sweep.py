"""`python -m launch.sweep`: sfagents/launch/sweep.py."""

if __name__ == "__main__":
    from launch import shim

    shim.run("sweep")
