"""The compile-time changes of `sfagents.compilation` leave every number as it is."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
from compiles import Compiles

import sfagents  # noqa: F401 - applies the unrolled threefry lowering
from sfagents import compilation


def test_unrolled_threefry_gives_the_random123_known_answers():
    """Random123's known-answer vectors for threefry2x32 with 20 rounds."""
    from jax.extend.random import threefry_2x32

    assert compilation.unroll_threefry()  # the lowering table is where it is expected
    cases = [
        ((0x00000000, 0x00000000), (0x00000000, 0x00000000), (0x6B200159, 0x99BA4EFE)),
        ((0xFFFFFFFF, 0xFFFFFFFF), (0xFFFFFFFF, 0xFFFFFFFF), (0x1CB996FC, 0xBB002BE7)),
        ((0x13198A2E, 0x03707344), (0x243F6A88, 0x85A308D3), (0xC4923A9C, 0x483DF7A0)),
    ]
    hash_ = jax.jit(threefry_2x32)
    for key, count, expected in cases:
        out = hash_(np.asarray(key, np.uint32), np.asarray(count, np.uint32))
        assert [int(x) for x in out] == list(expected)


_DRAWS = """
import sys
import jax, numpy as np
if sys.argv[1] == "unrolled":
    import sfagents  # noqa: F401
k = jax.random.split(jax.random.key(7), 3)
draws = jax.jit(lambda k: (jax.random.key_data(jax.random.split(k[0], 5)),
    jax.random.uniform(k[1], (64,)), jax.random.truncated_normal(k[2], -2.0, 2.0, (64,))))(k)
print(np.concatenate([np.asarray(d).view(np.uint32).ravel() for d in draws]).tolist())
print("while" in jax.jit(jax.random.split).lower(k[0]).as_text())  # the hash's rolled loop
"""


def test_unrolled_threefry_draws_the_same_bits_as_the_rolled_loop():
    run = lambda how: (
        subprocess.run(  # noqa: E731
            [sys.executable, "-c", _DRAWS, how], capture_output=True, text=True, check=True
        ).stdout
    )
    (rolled, rolled_loop), (unrolled, unrolled_loop) = (
        run(how).splitlines() for how in ("rolled", "unrolled")
    )
    assert (rolled_loop, unrolled_loop) == ("True", "False")  # the patch took effect
    assert rolled == unrolled and len(rolled) > 100


def test_side_by_side_compiles_each_program_once_for_its_later_calls():
    f = jax.jit(lambda x: jnp.sin(x) @ x)
    g = jax.jit(lambda x, y: (x * y).sum())
    x = jnp.arange(16.0).reshape(4, 4)
    x1 = x + 1  # eager ops compile too: before counting
    y = jax.ShapeDtypeStruct((4, 4), jnp.float32)  # shapes suffice
    with Compiles() as ahead:
        compilation.side_by_side([(f, (x,)), (g, (x, y))])
    with Compiles() as later:
        outputs = f(x), g(x, x1)
    assert ahead.count == 2 and later.count == 0
    np.testing.assert_allclose(outputs[0], np.sin(np.asarray(x)) @ np.asarray(x), rtol=1e-6)
    assert float(outputs[1]) == float(np.sum(np.asarray(x) * (np.asarray(x) + 1)))


def test_side_by_side_compiles_a_repeated_program_once():
    """The same jitted function for arguments of the same shapes is one program (Fig. 6A's
    Pi12 and Pi34); other shapes are another."""
    f = jax.jit(lambda x: jnp.cos(x).sum())
    a, b, other = jnp.ones((3, 5)), jnp.zeros((3, 5)), jnp.ones((2, 5))
    with Compiles() as ahead:
        compilation.side_by_side([(f, (a,)), (f, (b,)), (f, (other,))])
    with Compiles() as later:
        f(a), f(b)
    assert ahead.count == 2 and later.count == 0
