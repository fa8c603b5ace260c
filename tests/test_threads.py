"""The threads of torch's intra-op pool and of the BLAS (issue 15): one by default,
``GXPROB_THREADS`` or ``gxprob.set_threads`` to change them, a ValidationError that says what to give
for a bad value, and ``import gxprob`` still without torch. Each check runs in a fresh interpreter,
since the thread counts belong to the process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import gxprob
from gxprob.errors import ValidationError

ROOT = Path(__file__).resolve().parent.parent

# a call that uses torch without planning: the task constraint's mode imports it on first use
TORCH_CALL = (
    "import sys, gxprob as gx\n"
    "assert 'torch' not in sys.modules\n"
    "gx.TaskConstraint([1.0], [0.5], task='pour').mode()\n"
    "import torch\n"
    "print(torch.get_num_threads())\n"
)


def _run(code: str, threads: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "GXPROB_THREADS"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    if threads is not None:
        env["GXPROB_THREADS"] = threads
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT
    )


def _threads(code: str = TORCH_CALL, threads: str | None = None) -> int:
    out = _run(code, threads)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


def test_torch_runs_one_intra_op_thread_by_default() -> None:
    assert _threads() == 1


def test_the_environment_variable_sets_the_count() -> None:
    assert _threads(threads="2") == 2
    assert _threads(threads=" 3 ") == 3


def test_auto_leaves_torch_its_own_default() -> None:
    own = _threads("import torch\nprint(torch.get_num_threads())\n")
    assert _threads(threads="auto") == own


def test_torch_imported_before_gxprob_gets_the_choice_too() -> None:
    code = "import torch\nimport gxprob\nprint(torch.get_num_threads())\n"
    assert _threads(code) == 1
    assert _threads(code, threads="2") == 2


def test_set_threads_changes_the_count_at_run_time() -> None:
    before = "import gxprob, torch\ngxprob.set_threads(2)\nprint(torch.get_num_threads())\n"
    after = "import gxprob\ngxprob.set_threads(2)\nimport torch\nprint(torch.get_num_threads())\n"
    back = "import gxprob, torch\ngxprob.set_threads(2)\ngxprob.set_threads(1)\nprint(torch.get_num_threads())\n"
    assert _threads(before) == 2
    assert _threads(after) == 2
    assert _threads(back) == 1


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5", ""])
def test_a_bad_environment_value_raises_a_validation_error(value: str) -> None:
    code = (
        "try:\n"
        "    import gxprob\n"
        "except Exception as exc:\n"  # gxprob.errors cannot be imported before gxprob
        "    print(f'{type(exc).__module__}.{type(exc).__name__}:', exc)\n"
        "else:\n"
        "    print('imported')\n"
    )
    out = _run(code, threads=value)
    assert out.returncode == 0, out.stderr
    if value == "":  # an empty variable is as good as none
        assert out.stdout.strip() == "imported"
    else:
        assert out.stdout.startswith("gxprob.errors.ValidationError:"), out.stdout
        assert "GXPROB_THREADS" in out.stdout and "'auto'" in out.stdout


@pytest.mark.parametrize("value", [0, -2, 1.5, "many", True, None])
def test_a_bad_argument_raises_a_validation_error(value: object) -> None:
    with pytest.raises(ValidationError, match="positive integer"):
        gxprob.set_threads(value)  # type: ignore[arg-type]


# numpy's and scipy's BLAS pools, as threadpoolctl sees them
BLAS = (
    "from threadpoolctl import threadpool_info\n"
    "print(sorted({p['num_threads'] for p in threadpool_info() if p['user_api'] == 'blas'}))\n"
)


def _blas(code: str, threads: str | None = None) -> list[int]:
    out = _run(code + BLAS, threads)
    assert out.returncode == 0, out.stderr
    return [int(n) for n in out.stdout.strip().strip("[]").split(",")]


def test_the_blas_runs_one_thread_by_default_whatever_the_import_order() -> None:
    assert _blas("import gxprob, numpy, scipy.linalg\n") == [1]
    assert _blas("import numpy, scipy.linalg, gxprob\n") == [1]
    assert _blas("import numpy, gxprob, scipy.linalg\n") == [1]
    assert _blas("import gxprob, torch, scipy.linalg\n") == [1]


def test_the_blas_follows_the_choice() -> None:
    assert _blas("import gxprob, numpy, scipy.linalg\n", threads="2") == [2]
    own = _blas("import numpy, scipy.linalg\n")
    assert _blas("import gxprob, numpy, scipy.linalg\n", threads="auto") == own
    back = "import gxprob, numpy, scipy.linalg\ngxprob.set_threads(2)\ngxprob.set_threads('auto')\n"
    assert _blas(back) == own


def test_import_gxprob_does_not_import_torch() -> None:
    code = "import sys, gxprob\nprint(int('torch' in sys.modules))\n"
    assert _threads(code) == 0
    assert _threads(code, threads="2") == 0
