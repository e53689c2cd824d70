"""The built-in environments' constructors: a bad argument is one line naming the config
field, the value and what is allowed (conformance itself: tests/test_mo_gymnasium.py)."""

import pytest

from sfagents import envs


@pytest.mark.parametrize(
    "name, kwargs, message",
    [
        (
            "four_room",
            {"maze": ["_G", "X"]},
            "env.kwargs.maze=('_G', 'X') is invalid: allowed rows",
        ),
        ("four_room", {"maze": ["_ 4G"]}, "env.kwargs.maze=('_ 4G',) is invalid"),
        ("four_room", {"maze": ["_  G"]}, "one shape"),
        ("four_room", {"episode_length": 0}, "env.kwargs.episode_length=0 is invalid: must be"),
        ("deep_sea_treasure", {"map": "spiral"}, "env.kwargs.map='spiral' is invalid: allowed"),
        ("deep_sea_treasure", {"float_state": 1}, "env.kwargs.float_state=1 is invalid"),
        ("minecart", {"frame_skip": 0}, "env.kwargs.frame_skip=0 is invalid: must be an int"),
        ("minecart", {"precision": "float16"}, "env.kwargs.precision='float16' is invalid"),
        ("minecart", {"precision": "float64"}, "float64 needs JAX's 64-bit mode"),
        ("minecart", {"capacity": -1.0}, "env.kwargs.capacity=-1.0 is invalid: must be"),
        ("minecart", {"mines": []}, "env.kwargs.mines=[] is invalid: allowed one"),
    ],
)
def test_a_bad_argument_is_one_line_naming_the_field(name, kwargs, message):
    with pytest.raises(envs.EnvError) as raised:
        envs.make(name, kwargs)
    assert message in str(raised.value)
    assert "\n" not in str(raised.value)


@pytest.mark.parametrize(
    "name", ["four_room", "deep_sea_treasure", "minecart", "resource_gathering", "fruit_tree"]
)
def test_each_builtin_declares_the_protocol(name):
    env = envs.make(name)
    assert all(isinstance(n, int) and n > 0 for n in env.obs_shape)
    assert env.default_params().w.shape == (env.num_features,)
    assert env.with_episode_length(7).episode_length == 7
    assert envs.make(name, env.spec()) == env  # a library's saved spec rebuilds it


@pytest.mark.parametrize("name", ["four_room", "deep_sea_treasure", "minecart"])
def test_each_port_has_configs_that_validate(name):
    from sfagents import config
    from sfagents.configs import mo_env

    for agent in ("sf", "dqn"):
        c = config.validate(mo_env.get_config(f"env={name},agent={agent},quick"))
        assert c.env == envs.make(name).with_episode_length(c.env.episode_length)
    gpi = mo_env.get_config(f"env={name},agent=gpi")
    env = envs.make(name)
    assert all(len(w) == env.num_features for w in gpi.gpi_eval.tasks)
    with pytest.raises(ValueError, match="env='pong' is invalid"):
        mo_env.get_config("env=pong")
