"""`sfagents.runtime`: opt-in, and speed only. Importing sfagents changes nothing in JAX;
`enable()` lowers threefry unrolled (the same bits), compiles side by side, builds
`jit_once` unoptimised, and sets the device count and the compilation cache default."""

import functools
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
from compiles import Compiles

from sfagents.runtime import cache, programs, threefry

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Every module; of the launchers (programs, whose absl flags are theirs alone) one.
EVERY_MODULE = (
    "import importlib, pkgutil, sfagents, sfagents.agents, sfagents.envs, sfagents.train\n"
    "for m in pkgutil.walk_packages(sfagents.__path__, 'sfagents.'):\n"
    "    if not m.name.startswith('sfagents.launch.') or m.name == 'sfagents.launch.main':\n"
    "        importlib.import_module(m.name)\n"
)
# What sfagents' modules import besides JAX: some of them register lowering rules too.
LIBRARIES = "import flax.linen, matplotlib.pyplot, ml_collections, optax, orbax.checkpoint, tqdm\n"
ENABLE = "import sfagents.runtime\nsfagents.runtime.enable()\n"

_STATE = """
import functools
import json
import jax
from jax._src.interpreters import mlir
from jax._src.random import threefry2x32 as t


def qualname(fn):
    if isinstance(fn, functools.partial):
        return f"{qualname(fn.func)}(**{fn.keywords})"
    return f"{getattr(fn, '__module__', '')}.{getattr(fn, '__qualname__', type(fn).__name__)}"


def name(entry):  # with the functions it closes over: mlir.lower_fun's are all f_lowered
    inner = []
    for cell in getattr(entry.rule, "__closure__", None) or ():
        try:
            inner += [qualname(cell.cell_contents)] if callable(cell.cell_contents) else []
        except ValueError:  # an empty cell
            pass
    return f"{qualname(entry.rule)}({', '.join(inner)})"


cpu = mlir._platform_specific_lowerings["cpu"][t.threefry2x32_p].rule
print(json.dumps({
    "threefry_cpu": name(mlir._platform_specific_lowerings["cpu"][t.threefry2x32_p]),
    "jax_own": cpu is t._threefry2x32_cpu_lowering_rule,
    "unrolled": cpu is t._threefry2x32_lowering_rule,
    "rolled_loop": "while" in jax.jit(jax.random.split).lower(jax.random.key(0)).as_text(),
    "lowerings": {
        f"{prim}/{platform}": name(entry)
        for platform, table in mlir._platform_specific_lowerings.items()
        for prim, entry in table.items()
    },
    "common_lowerings": {str(prim): name(entry) for prim, entry in mlir._lowerings.items()},
    "config": {k: repr(v) for k, v in jax.config.values.items()},
}))
"""


def python(code: str, *args, env=None) -> str:
    """`python -c code args` in a fresh interpreter from the repository root: its stdout."""
    run = subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=ROOT,
        env={**(env or os.environ), "PYTHONPATH": ROOT},
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    return run.stdout


# The tests' environment with XLA's default fusion emitters: the build where `enable()`
# unrolls the hash (with the tests' loop emitters, JAX's rolled loop compiles sooner).
FUSION_EMITTERS = {
    **os.environ,
    "XLA_FLAGS": " ".join(
        f for f in os.environ.get("XLA_FLAGS", "").split() if f != threefry.LOOP_EMITTERS
    ),
}


@functools.cache
def jax_state(first: str, emitters: str = "tests") -> dict:
    """JAX's lowering tables and settings in an interpreter that ran `first` (read once),
    under the tests' XLA flags or, with emitters="fusion", `FUSION_EMITTERS`."""
    env = FUSION_EMITTERS if emitters == "fusion" else None
    return json.loads(python(first + _STATE, env=env).splitlines()[-1])


def test_importing_sfagents_changes_nothing_in_jax():
    jax_only, libraries, imported = (jax_state(c) for c in ("", LIBRARIES, EVERY_MODULE))
    assert jax_only["jax_own"] and jax_only["rolled_loop"]
    for key in ("threefry_cpu", "jax_own", "unrolled", "rolled_loop"):
        assert imported[key] == jax_only[key], key
    for key in ("lowerings", "common_lowerings", "config"):
        assert imported[key] == libraries[key], key


def test_enable_lowers_threefry_unrolled_on_the_cpu_unless_xla_emits_plain_loops():
    assert threefry.LOOP_EMITTERS in os.environ["XLA_FLAGS"].split()  # conftest.py's build
    jax_only, enabled = jax_state(""), jax_state(EVERY_MODULE + ENABLE, "fusion")
    assert enabled["unrolled"] and not enabled["jax_own"] and not enabled["rolled_loop"]
    assert enabled["threefry_cpu"] != jax_only["threefry_cpu"]
    loops = jax_state(EVERY_MODULE + ENABLE)
    assert loops["jax_own"] and loops["rolled_loop"]
    assert loops["threefry_cpu"] == jax_only["threefry_cpu"]


_DRAWS = """
import sys
import jax, numpy as np
from jax.extend.random import threefry_2x32
if sys.argv[1] == "unrolled":
    import sfagents.runtime
    sfagents.runtime.enable()
k = jax.random.split(jax.random.key(7), 3)
draws = jax.jit(lambda k: (jax.random.key_data(jax.random.split(k[0], 5)),
    jax.random.uniform(k[1], (64,)), jax.random.truncated_normal(k[2], -2.0, 2.0, (64,))))(k)
print(np.concatenate([np.asarray(d).view(np.uint32).ravel() for d in draws]).tolist())
print("while" in jax.jit(jax.random.split).lower(k[0]).as_text())  # the hash's rolled loop
hash_ = jax.jit(threefry_2x32)
for key, count in [((0, 0), (0, 0)), ((0xFFFFFFFF,) * 2, (0xFFFFFFFF,) * 2),
                   ((0x13198A2E, 0x03707344), (0x243F6A88, 0x85A308D3))]:
    print([int(x) for x in hash_(np.asarray(key, np.uint32), np.asarray(count, np.uint32))])
"""
# Random123's known-answer vectors for threefry2x32 with 20 rounds.
KNOWN_ANSWERS = [
    str([0x6B200159, 0x99BA4EFE]),
    str([0x1CB996FC, 0xBB002BE7]),
    str([0xC4923A9C, 0x483DF7A0]),
]


def test_unrolled_threefry_draws_the_bits_of_the_rolled_loop_and_the_known_answers():
    (rolled, rolled_loop, *rolled_hashes), (unrolled, unrolled_loop, *unrolled_hashes) = (
        python(_DRAWS, how, env=FUSION_EMITTERS).splitlines() for how in ("rolled", "unrolled")
    )
    assert (rolled_loop, unrolled_loop) == ("True", "False")  # the lowering took effect
    assert rolled == unrolled and len(rolled) > 100
    assert rolled_hashes == unrolled_hashes == KNOWN_ANSWERS


_GATES = """
import sys
import jax, jax.numpy as jnp
sys.path.insert(0, "tests")
from compiles import Compiles
from sfagents import runtime

jitted = []
plain_jit = jax.jit
jax.jit = lambda fn, **kwargs: jitted.append(kwargs) or plain_jit(fn, **kwargs)
for step in ("plain", "enabled"):
    if step == "enabled":
        runtime.enable()
    f, x = plain_jit(lambda x: jnp.sin(x) + len(step)), jnp.ones(3)
    with Compiles() as ahead:
        runtime.side_by_side([(f, (x,))])
    runtime.jit_once(lambda x: x * 2)
    print(step, ahead.count, sorted(jitted.pop()))
"""


def test_side_by_side_and_jit_once_are_plain_jax_until_the_runtime_is_enabled():
    """In a plain session side_by_side compiles nothing and jit_once is `jax.jit`."""
    assert python(_GATES).splitlines() == ["plain 0 []", "enabled 1 ['compiler_options']"]


_DEVICES = """
import sys
import jax
import sfagents.runtime
sfagents.runtime.enable(cpu_devices=int(sys.argv[1]))
print(jax.device_count())
"""


def test_enable_sets_the_cpu_device_count_unless_the_environment_names_one():
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    assert python(_DEVICES, "3", env=env).strip() == "3"
    named = {**env, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    assert python(_DEVICES, "3", env=named).strip() == "2"
    assert python(_DEVICES, "3", env={**env, "JAX_NUM_CPU_DEVICES": "1"}).strip() == "1"


def test_the_compilation_cache_defaults_to_the_users_cache_and_empty_turns_it_off():
    env = {}
    cache.set_compilation_cache_default(env)
    assert env["JAX_COMPILATION_CACHE_DIR"] == os.path.expanduser("~/.cache/sfagents/jax")
    given, off = {"JAX_COMPILATION_CACHE_DIR": "/x"}, {"JAX_COMPILATION_CACHE_DIR": ""}
    cache.set_compilation_cache_default(given)
    cache.set_compilation_cache_default(off)
    assert given == {"JAX_COMPILATION_CACHE_DIR": "/x"} and off == {}


def test_side_by_side_compiles_each_program_once_for_its_later_calls():
    f = jax.jit(lambda x: jnp.sin(x) @ x)
    g = jax.jit(lambda x, y: (x * y).sum())
    x = jnp.arange(16.0).reshape(4, 4)
    x1 = x + 1  # eager ops compile too: before counting
    y = jax.ShapeDtypeStruct((4, 4), jnp.float32)  # shapes suffice
    with Compiles() as ahead:
        programs.compile_side_by_side([(f, (x,)), (g, (x, y))])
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
        programs.compile_side_by_side([(f, (a,)), (f, (b,)), (f, (other,))])
    with Compiles() as later:
        f(a), f(b)
    assert ahead.count == 2 and later.count == 0


def test_only_jax_private_imports_jax_private_modules():
    """`jax._src` appears in one module of sfagents: runtime/jax_private.py."""
    package = os.path.join(ROOT, "sfagents")
    found = []
    for folder, _, files in os.walk(package):
        for name in files:
            path = os.path.join(folder, name)
            if name.endswith(".py") and "jax._src" in open(path).read():
                found.append(os.path.relpath(path, package))
    assert found == [os.path.join("runtime", "jax_private.py")]


def test_without_jaxs_private_lowering_table_threefry_stays_jaxs_own(monkeypatch):
    """A JAX whose private modules moved (simulated by hiding them from the import system):
    `unroll_threefry` says so and registers nothing, and random numbers still draw."""
    from jax._src.interpreters import mlir
    from jax._src.random import threefry2x32 as t

    from sfagents.runtime import jax_private

    assert jax_private.threefry_lowering()[1] is t.threefry2x32_p
    before = dict(mlir._platform_specific_lowerings["cpu"])
    monkeypatch.setitem(sys.modules, "jax._src.random", None)
    assert jax_private.threefry_lowering() is None
    assert threefry.unroll_threefry() is False
    assert dict(mlir._platform_specific_lowerings["cpu"]) == before
    assert jax.random.uniform(jax.random.key(0)).shape == ()
