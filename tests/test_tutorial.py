"""docs/tutorial.ipynb, executed top to bottom at its tiny scale (SFAGENTS_TUTORIAL_SCALE=tiny)
in a kernel of this interpreter: every cell runs, both figures are drawn, nothing is written
where it runs, and the numbers it prints say what its text says.

Tolerances, from runs at the tiny scale (one seed, 3,000 training episodes, 200 evaluation
episodes per task; seeds 0-5 of it measured by training them as one run) and at the full
scale (4 seeds, 20,000 episodes, 500 evaluation episodes):

- GPE: psi at the start predicts the discounted sums of phi the policies' episodes collect.
  Over seeds 0-5 the worst of the 4 entries was off by 0.39 (the notebook's own seed: 0.18),
  both sides averages over 200 different rooms. `GPE_TOLERANCE` (0.6) is 1.5 times that; a
  psi of the other policy, or of the other feature, is off by 1.3 or more.
- GPI against the better of the two policies, each following its own w, on each of the nine
  new tasks (paired: the same rooms). Discounted by the SFs' gamma, the value GPI's theorem
  is about, GPI fell short on no task of seeds 0-5 and by 0.035 (of 1.16) on one task at
  the full scale: `GPI_DISCOUNTED_TOLERANCE` (0.1) is about 3 times that. By the 50-step
  return the text says GPI may trail a little: over seeds 0-5 by 0.23 at worst (a paired
  standard error of 0.08), at the full scale by 0.36 (theta = -45); `GPI_TOLERANCE` (0.5).
  A GPI that followed the wrong policy falls short by 0.9 (discounted) and 2 (returns) or
  more on six of the nine tasks. Its gain at theta = 45 (both weights positive) was at least
  0.44 discounted and 1.7 by the return over seeds 0-5: `GAIN_MIN` asks for half of each.
  (At 2,000 training episodes one seed in six trailed by 0.55 by the return, hence 3,000.)
- The inferred w: the rewards' noise (sd 0.1) over the about 50 steps that collect an
  object gives each entry a standard error of about 0.02, an angle of about 1 degree;
  measured, the cosine is 0.9998. `COSINE_MIN` (0.99, an angle of 8 degrees) and
  `W_ERROR_MAX` (0.1 per entry, 5 standard errors) fail for a regression that swaps the
  features or a sign (a cosine of 0.6 or less for w = (1, -0.5)).
- GPI with the inferred w against GPI with the true w: only w's direction matters to GPI,
  so on the same rooms the two act alike except at near-ties; measured, 3.652 and 3.645
  (full scale: 4.166 and 4.183). `GPI_TOLERANCE` bounds their difference, and GPI's
  shortfall from the better policy (full scale: 0.13 behind pi_1 on this task).

About 15-20 s (one cell trains for about 7 s); a cell that runs past `CELL_TIMEOUT_S` fails.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys

import nbformat
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from launcher import environment
from nbclient import NotebookClient

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOK = os.path.join(ROOT, "docs", "tutorial.ipynb")
CELL_TIMEOUT_S = 120
GPE_TOLERANCE = 0.6
GPI_TOLERANCE = 0.5
GPI_DISCOUNTED_TOLERANCE = 0.1
GAIN_MIN = {"discounted": 0.2, "return": 0.8}  # at theta = 45
COSINE_MIN = 0.99
W_ERROR_MAX = 0.1
NUM = r"([-+]?\d+\.\d+)"


def kernel_manager(tmp_path) -> AsyncKernelManager:
    """A kernel of this interpreter (sys.executable), whatever kernelspecs are installed."""
    spec = tmp_path / "kernels" / "sfagents-tutorial"
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    kernel = {"argv": argv, "display_name": "sfagents tutorial", "language": "python"}
    (spec / "kernel.json").write_text(json.dumps(kernel))
    specs = KernelSpecManager(kernel_dirs=[str(spec.parent)])
    return AsyncKernelManager(kernel_name="sfagents-tutorial", kernel_spec_manager=specs)


def run_notebook(tmp_path):
    """The executed notebook, with a final cell added that prints the kernel's interpreter."""
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell("import sys\nprint('KERNEL', sys.executable)"))
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    client = NotebookClient(
        nb,
        km=kernel_manager(tmp_path),
        timeout=CELL_TIMEOUT_S,
        resources={"metadata": {"path": str(cwd)}},
    )
    client.execute(env=dict(environment(), SFAGENTS_TUTORIAL_SCALE="tiny"))
    return nb


def test_the_tutorial_runs_and_shows_what_it_says(tmp_path):
    nb = run_notebook(tmp_path)
    code = [cell for cell in nb.cells if cell.cell_type == "code"]
    outputs = [out for cell in code for out in cell.outputs]
    assert all(cell.execution_count for cell in code)  # every cell ran (an error raises)
    assert not [out for out in outputs if out.output_type == "error"]
    text = "".join(out.text for out in outputs if out.get("name") == "stdout")
    assert f"KERNEL {sys.executable}\n" in text
    assert "scale tiny:" in text
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert len(images) == 2, text  # the SF maps and the returns on the new tasks
    assert not os.listdir(tmp_path / "cwd")  # it writes into a temporary directory only

    # GPE: psi's predictions against the policies' episodes.
    vectors = rf"psi predicts \[{NUM}, {NUM}\]\s+episodes collect \[{NUM}, {NUM}\]"
    gpe = re.findall(rf"pi_\d: {vectors}", text)
    assert len(gpe) == 2, text
    for row in gpe:
        predicted, measured = [float(x) for x in row[:2]], [float(x) for x in row[2:]]
        for a, b in zip(predicted, measured, strict=True):
            assert abs(a - b) < GPE_TOLERANCE, (row, text)

    # GPI on the nine new tasks against the better policy, by the return and discounted.
    rows = re.findall(
        rf"^\s*(-?\d+)\s+\[{NUM}, {NUM}\]\s+{NUM} \+- {NUM}" + rf"\s+{NUM}" * 5 + r"$", text, re.M
    )
    assert len(rows) == 9, text
    for row in rows:
        theta, x = int(row[0]), [float(v) for v in row[1:]]
        w, (gpi, _sem, *alone), (gpi_d, *alone_d) = x[:2], x[2:6], x[6:]
        assert w not in ([1.0, 0.0], [0.0, 1.0])  # none is a training task
        assert gpi >= max(alone) - GPI_TOLERANCE, (row, text)
        assert gpi_d >= max(alone_d) - GPI_DISCOUNTED_TOLERANCE, (row, text)
        if theta == 45:
            assert gpi - max(alone) > GAIN_MIN["return"], (row, text)
            assert gpi_d - max(alone_d) > GAIN_MIN["discounted"], (row, text)
    assert 45 in [int(row[0]) for row in rows]

    # Task inference: the inferred w points where the true one does.
    true = [float(x) for x in re.search(rf"true w\s+= \[{NUM}, {NUM}\]", text).groups()]
    found = [float(x) for x in re.search(rf"inferred w = \[{NUM}, {NUM}\]", text).groups()]
    cosine = sum(a * b for a, b in zip(true, found, strict=True)) / (
        math.hypot(*true) * math.hypot(*found)
    )
    assert cosine > COSINE_MIN, (true, found)
    assert max(abs(a - b) for a, b in zip(true, found, strict=True)) < W_ERROR_MAX, (true, found)

    # GPI with the inferred w: as good as with the true w, and as the better policy.
    with_hat = float(re.search(rf"GPI with the inferred w: {NUM}", text).group(1))
    with_true = float(re.search(rf"GPI with the true w:\s+{NUM}", text).group(1))
    alone = re.search(rf"each policy by itself:\s+pi_1 {NUM}\s+pi_2 {NUM}", text).groups()
    assert abs(with_hat - with_true) <= GPI_TOLERANCE, text
    assert with_hat >= max(float(x) for x in alone) - GPI_TOLERANCE, text
