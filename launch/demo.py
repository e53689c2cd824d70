"""`python -m launch.demo`: sfagents/launch/demo.py."""

if __name__ == "__main__":
    from launch import shim

    shim.run("demo")
