"""`python -m launch.main`: sfagents/launch/main.py."""

if __name__ == "__main__":
    from launch import shim

    shim.run("main")
