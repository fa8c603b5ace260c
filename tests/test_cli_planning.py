"""gxprob plan / decompose / trials and observe --sim, driven by typer's CliRunner on real SQLite
files, real planning and real PyBullet trials (small k and few proposals keep each test fast)."""

from __future__ import annotations

import re
import shlex
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

import gxprob as gx
from gxprob.cli import app
from tests.conftest import require_ycb

ENV = {"COLUMNS": "200"}  # wide enough that rich wraps no table cell
PROPOSALS = "128"


def run(*args: str):
    return CliRunner().invoke(app, list(args), env=ENV)


@pytest.fixture(scope="module")
def base_kb(tmp_path_factory):
    """paper2014 (fig6 teaching) and a simulated carton seen from two opposite sides."""
    path = str(tmp_path_factory.mktemp("kb") / "kb.sqlite")
    assert run("load-pack", "paper2014", "--kb", path).exit_code == 0
    for azimuth in ("0", "180"):
        out = run("observe", "carton", "--sim", "box:0.06x0.06x0.12", "--azimuth", azimuth,
                  "--kb", path)  # fmt: skip
        assert out.exit_code == 0, out.output
    return path


@pytest.fixture
def kb(base_kb, tmp_path):
    """A private copy of the module's knowledge base (tests record trials into it)."""
    path = tmp_path / "kb.sqlite"
    shutil.copy(base_kb, path)
    return str(path)


def test_plan_prints_the_api_answer(kb):
    out = run("plan", "salt cuboid", "--task", "shake", "-k", "2", "--proposals", PROPOSALS,
              "--kb", kb)  # fmt: skip
    assert out.exit_code == 0, out.output
    with gx.KnowledgeBase.open(kb) as base:
        plans = base.plan("salt cuboid", "shake", k=2, seed=0, proposals=int(PROPOSALS))
        assert base.trials() == []  # planning alone records nothing
    # the same seed gives the same plans: the printed numbers are the API's
    assert f"ESS {plans.ess:.1f} of {PROPOSALS} proposals" in out.output
    assert f"log normaliser {plans.log_normalizer:.3f}" in out.output
    table = out.output.split("best first")[1]
    for i in range(len(plans)):
        x, y, z = plans.poses[i][:3, 3]
        row = re.search(rf"^\s*{i + 1}\s+(.*)$", table, re.M)
        assert row is not None, out.output
        cells = row.group(1)
        assert f"{plans.fractions[i]:.3f}" in cells and f"{x:+.3f} {y:+.3f} {z:+.3f}" in cells
    assert "trial" not in table  # no trial column without --execute


def test_plan_within_a_budget_says_how_much_of_the_search_ran(kb):
    out = run("plan", "salt cuboid", "--task", "shake", "-k", "1", "--budget-ms", "1",
              "--kb", kb)  # fmt: skip
    assert out.exit_code == 0, out.output
    # a 1 ms budget: one batch of 64 of the 1024 proposals (6 %), over the budget
    assert re.search(r"within 1 ms: 6 % of the search in \d+ ms \(over the budget\)", out.output)
    bad = run("plan", "salt cuboid", "--task", "shake", "--budget-ms", "-3", "--kb", kb)
    assert bad.exit_code != 0 and "budget_ms must be a positive" in bad.output


def test_execute_records_trials_that_trials_lists(kb):
    out = run("plan", "carton", "--task", "shake", "-k", "2", "--proposals", PROPOSALS,
              "--execute", "--kb", kb)  # fmt: skip
    assert out.exit_code == 0, out.output
    m = re.search(r"executed (\d+) grasps in PyBullet: (\d+) succeeded", out.output)
    assert m is not None, out.output
    n, won = int(m.group(1)), int(m.group(2))
    with gx.KnowledgeBase.open(kb) as base:
        stored = base.trials()
    assert len(stored) == n >= 1
    assert [t["info"]["rank"] for t in stored] == list(range(1, n + 1))
    assert {t["object_name"] for t in stored} == {"carton"}
    assert {t["task"] for t in stored} == {"shake"}
    assert sum(t["success"] for t in stored) == won
    # a pack object executes on its pack shape, with no simulated view taken
    out = run("plan", "salt cuboid", "-k", "1", "--proposals", PROPOSALS, "--execute",
              "--kb", kb)  # fmt: skip
    assert out.exit_code == 0, out.output
    listed = run("trials", "--kb", kb)
    assert listed.exit_code == 0
    assert f"{n + 1} trials, oldest first" in listed.output
    only = run("trials", "--object", "carton", "--task", "shake", "--kb", kb)
    assert f"{n} trials" in only.output and "salt cuboid" not in only.output
    for t in stored:  # one row per trial, with its outcome
        outcome = "success" if t["success"] else t["stage"]
        assert re.search(rf"^\s*{t['id']}\s+carton\s+shake\s+{outcome}\s", only.output, re.M)
    assert f"{won} of {n} succeeded" in only.output
    assert (
        "no trials recorded for carton / pour"
        in run("trials", "--object", "carton", "--task", "pour", "--kb", kb).output
    )


def test_execute_needs_a_simulated_counterpart(kb, tmp_path):
    from gxprob.geometry.synthetic import Primitive, primitive_view

    cloud = primitive_view(Primitive("box", (0.05, 0.08, 0.15))).to_file(tmp_path / "v.ply")
    assert run("observe", str(cloud), "real carton", "--kb", kb).exit_code == 0
    out = run("plan", "real carton", "--execute", "-k", "1", "--kb", kb)
    assert out.exit_code == 2
    assert "no simulated counterpart" in out.output and "without --execute" in out.output
    assert out.output.startswith("error:") and out.output.count("\n") == 1  # one line
    # a pack object's name on a cloud that is not the pack's shape is no counterpart either
    other = str(tmp_path / "other.sqlite")
    big = primitive_view(Primitive("box", (0.2, 0.2, 0.3))).to_file(tmp_path / "big.ply")
    assert run("observe", str(big), "salt cylinder", "--kb", other).exit_code == 0
    out = run("plan", "salt cylinder", "--execute", "--kb", other)
    assert out.exit_code == 2 and "no simulated counterpart" in out.output
    out = run("plan", "carton", "--task", "cut", "--execute", "--kb", kb)
    assert out.exit_code == 2 and "'cut' is not one" in out.output
    with gx.KnowledgeBase.open(kb) as base:
        assert base.trials() == []  # nothing ran


def test_observe_a_simulated_object(kb):
    with gx.KnowledgeBase.open(kb) as base:
        assert base.object("carton").n_views == 2
        a, b = base.view("carton", 0).points, base.view("carton", 1).points
    # the two views see opposite faces: +x at azimuth 0, -x at azimuth 180 (box half-width 0.03)
    assert np.median(a[:, 0]) > 0.01 and np.median(b[:, 0]) < -0.01
    cases = {
        ("carton", "--sim", "box:0.06x0.06x0.2"): "already has views of another simulated",
        ("salt cylinder", "--sim", "cylinder:r=0.033,h=0.141"): "already has views of no simulated",
        ("x", "--sim", "box:0.06x0.06"): "has 2 sizes",
        ("x", "--sim", "sphere:0.1"): "cannot read the simulated shape",
        ("x", "--sim", "box:0.06x0.06x9"): "between 0.005 and 1 m",
        ("x", "--sim", "box:1x1x1", "--ycb", "banana"): "not both",
        ("x", "y", "--sim", "box:0.06x0.06x0.12"): "usage: observe NAME --sim",
        ("only-a-name",): "usage: observe CLOUD NAME",
    }
    for args, message in cases.items():
        out = run("observe", *args, "--kb", kb)
        assert out.exit_code == 2 and message in out.output, (args, out.output)


def test_observe_a_ycb_object_and_execute(kb):
    ycb = str(require_ycb())
    out = run("observe", "mustard", "--ycb", "mustard_bottle", "--ycb-dir", ycb, "--kb", kb)
    assert out.exit_code == 0, out.output
    out = run("plan", "mustard", "-k", "1", "--proposals", PROPOSALS, "--execute", "--kb", kb)
    assert out.exit_code == 0, out.output
    with gx.KnowledgeBase.open(kb) as base:
        (trial,) = base.trials()
    assert trial["object_name"] == "mustard" and trial["task"] is None
    out = run("observe", "m2", "--ycb", "no_such_thing", "--ycb-dir", ycb, "--kb", kb)
    assert out.exit_code == 2 and "no YCB object 'YcbNoSuchThing'" in out.output


REGION_ROW = re.compile(
    r"^\s*\d+\s+\d+\s+\d\.\d{3}\s+\d+\s+[+-]\d\.\d{3} [+-]\d\.\d{3} [+-]\d\.\d{3}\s*$", re.M
)


def assert_prints_decomposition(output: str, d) -> None:
    """``gxprob decompose`` printed exactly ``d``: its regions in order, or its reason."""
    rows = REGION_ROW.findall(output)
    if d.is_empty:
        assert rows == [] and "no graspable region" in output, output
        assert " ".join(d.reason.split()) in " ".join(output.split()), output  # rich wraps lines
        return
    assert len(rows) == len(d), output
    for i, region in enumerate(d.regions, start=1):
        x, y, z = region.grasp.pose[:3, 3]
        pattern = (
            rf"^\s*{i}\s+{region.cluster}\s+{region.probability:.3f}\s+{len(region.ellipses.a)}\s+"
        )
        assert re.search(pattern + re.escape(f"{x:+.3f} {y:+.3f} {z:+.3f}"), output, re.M), output


def test_decompose_prints_the_regions_and_the_plot(kb, tmp_path):
    import matplotlib.image

    png = tmp_path / "regions.png"
    out = run("decompose", "carton", "--plot", str(png), "--kb", kb)
    assert out.exit_code == 0, out.output
    with gx.KnowledgeBase.open(kb) as base:
        d = base.decompose("carton")
    assert len(d) >= 1  # two opposite views show antipodal pairs
    assert_prints_decomposition(out.output, d)
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 300 and image.shape[1] > 300 and image[..., :3].std() > 0.01
    # one view: whether the model finds a region there or not, the command prints the API's answer
    single = run("decompose", "salt cylinder", "--kb", kb)
    assert single.exit_code == 0, single.output
    with gx.KnowledgeBase.open(kb) as base:
        assert_prints_decomposition(single.output, base.decompose("salt cylinder"))


def test_decompose_of_an_object_without_an_antipodal_pair_prints_the_reason(kb, tmp_path):
    # one face of a plate, bent 5 mm over 10 cm: every normal lies within 23 deg of +z, so no two
    # contacts face each other (an antipodal pair needs normals more than 90 deg apart)
    x, y = np.meshgrid(np.arange(0.0, 0.10, 0.002), np.arange(0.0, 0.04, 0.002))
    u = x.ravel() - 0.05
    points = np.stack([x.ravel(), y.ravel(), 0.02 - 2.0 * u**2], axis=1)
    normals = np.stack([4.0 * u, np.zeros_like(u), np.ones_like(u)], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    path = tmp_path / "plate.npz"
    gx.PointCloud(points, normals=normals, viewpoint=[0.05, 0.02, 0.6]).to_file(path)
    assert run("observe", str(path), "plate", "--kb", kb).exit_code == 0
    out = run("decompose", "plate", "--kb", kb)
    assert out.exit_code == 0, out.output
    with gx.KnowledgeBase.open(kb) as base:
        d = base.decompose("plate")
    assert d.is_empty and d.reason.startswith("no antipodal pair"), d.reason
    assert_prints_decomposition(out.output, d)
    assert "add a view from the other side" in " ".join(out.output.split())


def test_unknown_names_and_bad_options_exit_2(kb):
    for args in (
        ("plan", "ghost"),
        ("decompose", "ghost"),
        ("trials", "--object", "ghost"),
    ):
        out = run(*args, "--kb", kb)
        assert out.exit_code == 2 and "unknown object 'ghost'" in out.output, args
        assert out.output.count("\n") == 1
    out = run("plan", "carton", "-k", "0", "--kb", kb)
    assert out.exit_code == 2 and "must be positive" in out.output
    out = run("plan", "carton", "--task", "juggle", "--kb", kb)
    assert out.exit_code == 2 and "has not been taught" in out.output


SERVERS = ("studio", "serve")
"""Commands that serve until stopped: documented, not run here (tests/studio, tests/service)."""


@pytest.mark.parametrize("doc", ["README.md", "docs/tutorial.md"])
def test_the_documented_commands_run(doc, tmp_path, monkeypatch):
    """Every `gxprob` line of the docs' shell blocks that plan, execute or decompose runs as shown
    (with --proposals 128 added to plan lines for speed, and the YCB folder of this checkout)."""
    from tests.conftest import ROOT, YCB

    text = (ROOT / doc).read_text()
    blocks = [b for b in re.findall(r"```bash\n(.*?)```", text, flags=re.S) if "gxprob " in b]
    lines = [ln for b in blocks for ln in b.splitlines() if ln.startswith("gxprob ")]
    lines = lines[lines.index(next(ln for ln in lines if "load-pack" in ln)) :]
    assert any("--execute" in ln for ln in lines) and any("decompose" in ln for ln in lines)
    monkeypatch.chdir(tmp_path)
    for line in lines:
        args = shlex.split(line, comments=True)[1:]
        if args[0] in SERVERS:
            continue
        if "--ycb-dir" in args:
            if not YCB.is_dir():
                continue
            args[args.index("--ycb-dir") + 1] = str(YCB)
        if args[0] == "plan":
            args += ["--proposals", PROPOSALS]
        out = run(*args)
        assert out.exit_code == 0, (line, out.output)
    assert any(p.suffix == ".png" and p.stat().st_size > 1000 for p in tmp_path.iterdir())
