"""requirements.lock (what `make run` and `make test` install) against pyproject.toml."""

import pathlib
import re
import tomllib

from packaging.requirements import Requirement

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _locked() -> dict[str, tuple[str, list[str]]]:
    """name -> (version, hashes) of every package the lock pins."""
    text = (ROOT / "requirements.lock").read_text()
    out = {}
    for block in re.split(r"\n(?=[A-Za-z0-9])", text):
        m = re.match(r"([A-Za-z0-9_.\-]+)==(\S+)", block)
        if m:
            name = re.sub(r"[-_.]+", "-", m.group(1)).lower()
            out[name] = (m.group(2), re.findall(r"--hash=sha256:([0-9a-f]{64})", block))
    return out


def test_the_lock_pins_every_dependency_within_pyproject_s_ranges_with_hashes():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = project["dependencies"] + sum(project["optional-dependencies"].values(), [])
    locked = _locked()
    assert len(locked) > len(wanted)  # the dependencies' own dependencies too
    for line in wanted:
        req = Requirement(line)
        name = re.sub(r"[-_.]+", "-", req.name).lower()
        assert name in locked, f"{name} is not in requirements.lock: run `make lock`"
        version, hashes = locked[name]
        assert req.specifier.contains(version), f"{name}=={version} is outside {req.specifier}"
    assert all(hashes for _, hashes in locked.values()), "a pin without hashes"
    assert locked["ruff"][0] == "0.17.7"  # pinned in pyproject.toml too
