"""`python -m launch.reproduce`: sfagents/launch/reproduce.py."""

if __name__ == "__main__":
    from launch import shim

    shim.run("reproduce")
