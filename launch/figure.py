"""`python -m launch.figure`: sfagents/launch/figure.py."""

if __name__ == "__main__":
    from launch import shim

    shim.run("figure")
