"""Write the analysis notebooks of notebooks/ from the cell sources below (run after editing them).

Each notebook reads ``GXPROB_SMALL`` (set by the test suite) to shrink its work. After running
this script, run ``ruff format notebooks`` (``make test`` checks the notebooks' format).
"""

from __future__ import annotations

import re
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent.parent / "notebooks"

NB01 = [
    (
        "md",
        "# 01 · Attributes and induction (Hjelm et al. 2014, Fig. 3-4)\n\n"
        "The four objects of the paper, their attributes measured from one simulated Kinect view, and "
        "the induction of *pour*: the TRANSFER BY ATTRIBUTE rule and the Bayesian relevance model, "
        "before and after the mashed-potato box is relabelled as pourable.",
    ),
    (
        "code",
        "import os\n"
        "import matplotlib\n"
        "matplotlib.use('Agg')\n"
        "import matplotlib.pyplot as plt\n"
        "import numpy as np\n"
        "import gxprob as gx\n"
        "SMALL = bool(os.environ.get('GXPROB_SMALL'))\n"
        "kb = gx.KnowledgeBase.open(':memory:')\n"
        "kb.load_pack('paper2014', scenario='fig4')\n"
        "for o in kb.objects():\n"
        "    print(f\"{o.name:24s} elongation {np.round(o.attributes['elongation'], 3)}  \"\n"
        "          f\"roundness {o.attributes['roundness'][0]:.2f}  l_o/l_g {o.attributes['size'][0]:.2f}\")",
    ),
    ("md", "## Fig. 3: measured against the paper"),
    (
        "code",
        "paper = {'mashed potato cuboid': (0.76, 0.28, 2.76), 'cleaning spray cylinder': (0.34, 0.19, 2.75),\n"
        "         'salt cylinder': (0.46, 0.16, 2.02), 'salt cuboid': (0.54, 0.26, 1.93)}\n"
        "for name, (b, c, s) in paper.items():\n"
        "    o = kb.object(name)\n"
        "    e = o.attributes['elongation']\n"
        "    print(f'{name:24s} paper ({b:.2f}, {c:.2f}) {s:.2f}   gxprob ({e[0]:.3f}, {e[1]:.3f}) {o.attributes[\"size\"][0]:.3f}')",
    ),
    ("md", "## Fig. 4: the rule's decision over the elongation plane"),
    (
        "code",
        "query = kb.object('salt cylinder').attributes\n"
        "n = 30 if SMALL else 120\n"
        "g = np.linspace(0.0, 1.0, n)\n"
        "B, C = np.meshgrid(g, g)\n"
        "decision = np.zeros_like(B)\n"
        "prob = np.zeros_like(B)\n"
        "for i in range(n):\n"
        "    for j in range(n):\n"
        "        x = {**query, 'elongation': np.array([B[i, j], C[i, j]])}\n"
        "        belief = kb.predict_affordance(x, 'pour')\n"
        "        decision[i, j], prob[i, j] = belief.rule_decision, belief.probability\n"
        "fig, axes = plt.subplots(1, 2, figsize=(10, 4))\n"
        "for ax, field, title in ((axes[0], decision, 'rule decision'), (axes[1], prob, 'P(affords pour)')):\n"
        "    im = ax.contourf(B, C, field, levels=20, cmap='RdYlGn')\n"
        "    for o in kb.objects():\n"
        "        e = o.attributes['elongation']\n"
        "        ax.scatter(*e, c='k')\n"
        "        ax.annotate(o.name, e, fontsize=7)\n"
        "    ax.set(xlabel='b/a', ylabel='c/a', title=title)\n"
        "fig.colorbar(im, ax=axes[1])\n"
        "fig.savefig('fig4_induction.png' if not SMALL else os.devnull, format='png')\n"
        "kb.affords('salt cylinder', 'pour')",
    ),
    ("md", "## Relabelling the potato: elongation is disproved for pouring"),
    (
        "code",
        "before = kb.affords('mashed potato cuboid', 'pour')\n"
        "kb.teach(gx.Demonstration(task='pour', object='mashed potato cuboid', afforded=True))\n"
        "after = kb.affords('mashed potato cuboid', 'pour')\n"
        "for name in before.evidence:\n"
        "    print(f'{name:10s} relevance {before.evidence[name].relevance:.2f} -> {after.evidence[name].relevance:.2f}',\n"
        "          'irrelevant by rule' if after.evidence[name].irrelevant_by_rule else '')\n"
        "assert after.evidence['elongation'].relevance < 0.5",
    ),
]

NB02 = [
    (
        "md",
        "# 02 · Task constraints (Hjelm et al. 2014, Fig. 5-6)\n\n"
        "The mixture t(y) on the main axis for store, pour and shake, learned from the twelve "
        "demonstrations of Fig. 5, and how the posterior moves as demonstrations arrive.",
    ),
    (
        "code",
        "import os\n"
        "import matplotlib\n"
        "matplotlib.use('Agg')\n"
        "import matplotlib.pyplot as plt\n"
        "import numpy as np\n"
        "import gxprob as gx\n"
        "SMALL = bool(os.environ.get('GXPROB_SMALL'))\n"
        "kb = gx.KnowledgeBase.open(':memory:')\n"
        "kb.load_pack('paper2014', scenario='fig5')\n"
        "y = np.linspace(0, 1, 201 if SMALL else 1001)\n"
        "fig, ax = plt.subplots(figsize=(7, 3.5))\n"
        "for task in ('store', 'pour', 'shake'):\n"
        "    tc = kb.task_constraint(task)\n"
        "    ax.plot(y, np.exp(tc.log_prob(y)), label=f'{task} (mode {tc.mode():.2f})')\n"
        "ax.set(xlabel='fraction of the main axis (0 = bottom)', ylabel='t(y)')\n"
        "ax.legend()\n"
        "fig.savefig(os.devnull, format='png')",
    ),
    ("md", "## The posterior as demonstrations arrive (pour)"),
    (
        "code",
        "stream = gx.KnowledgeBase.open(':memory:')\n"
        "stream.load_pack('paper2014', scenario='none')\n"
        "modes = []\n"
        "for obj, frac in [('cleaning spray cylinder', 0.81), ('salt cylinder', 0.66), ('salt cuboid', 0.69),\n"
        "                  ('mashed potato cuboid', 0.80)]:\n"
        "    stream.teach(gx.Demonstration(task='pour', object=obj, grasp=frac))\n"
        "    tc = stream.task_constraint('pour')\n"
        "    modes.append(tc.mode())\n"
        "    print(f'after {obj:24s}: mode {tc.mode():.3f}, weights {np.round(tc.weights, 3)}')",
    ),
    ("md", "## Fig. 6: inferred fractions, clipped to where the palm stays on the object"),
    (
        "code",
        "kb6 = gx.KnowledgeBase.open(':memory:')\n"
        "kb6.load_pack('paper2014', scenario='fig6')\n"
        "paper = {('mashed potato cuboid', 'shake'): 0.44, ('cleaning spray cylinder', 'store'): 0.31,\n"
        "         ('cleaning spray cylinder', 'shake'): 0.50, ('salt cylinder', 'store'): 0.58,\n"
        "         ('salt cylinder', 'pour'): 0.50}\n"
        "for (obj, task), p in paper.items():\n"
        "    print(f'{obj:24s} {task:6s} paper {p:.2f}   gxprob {kb6.infer_fraction(obj, task):.2f}')",
    ),
]

NB05 = [
    (
        "md",
        "# 05 · Grasp trials and robustness (PyBullet)\n\n"
        "A box on the plane, gxprob's parallel-jaw hand, seeded grasp trials with execution "
        "noise, the task motions, and a robustness sweep in six directions (the graspability paper, eq. 1-5).",
    ),
    (
        "code",
        "import os\n"
        "import matplotlib\n"
        "matplotlib.use('Agg')\n"
        "import matplotlib.pyplot as plt\n"
        "import numpy as np\n"
        "from gxprob import sim\n"
        "from gxprob.geometry import se3\n"
        "SMALL = bool(os.environ.get('GXPROB_SMALL'))\n"
        "\n"
        "def side_grasp(centre, closing, approach):\n"
        "    x, z = np.asarray(closing, float), np.asarray(approach, float)\n"
        "    return se3.matrix_from_rotation_translation(np.stack([x, np.cross(z, x), z], axis=-1), centre)\n"
        "\n"
        "scene = sim.Scene(seed=0)\n"
        "box = scene.add_box((0.06, 0.06, 0.12), name='box')\n"
        "grasp = side_grasp([0.0, 0.0, 0.06], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0])\n"
        "results = [scene.trial(grasp, seed=s, noise=sim.GraspNoise()) for s in range(3 if SMALL else 20)]\n"
        "print('lift and hold:', sum(r.success for r in results), 'of', len(results))\n"
        "for task in ('pour', 'shake'):\n"
        "    r = scene.trial(grasp, task=task, seed=0)\n"
        "    print(task, r.success, r.stage)",
    ),
    ("md", "## A depth view of the box"),
    (
        "code",
        "cloud = scene.camera.capture('box', seed=0)\n"
        "p = cloud.points\n"
        "fig, ax = plt.subplots(figsize=(4, 4))\n"
        "ax.scatter(p[:, 0], p[:, 2], s=1)\n"
        "ax.set(xlabel='x (m)', ylabel='z (m)', title=f'{len(cloud)} points, one view', aspect='equal')\n"
        "fig.savefig(os.devnull, format='png')",
    ),
    ("md", "## Robustness: success as the grasp moves along +-x, +-y, +-z"),
    (
        "code",
        "result = sim.sweep(scene, grasp, step=0.01, steps=2 if SMALL else 4, seed=0)\n"
        "labels = ['+x', '-x', '+y', '-y', '+z', '-z']\n"
        "fig, ax = plt.subplots(figsize=(5, 3))\n"
        "ax.bar(labels, result.p_direction)\n"
        "ax.set(ylabel='p(g | m_i), eq. (4)', ylim=(0, 1))\n"
        "fig.savefig(os.devnull, format='png')\n"
        "print(dict(zip(labels, np.round(result.p_direction, 2), strict=True)))\n"
        "scene.close()",
    ),
]

NB03 = [
    (
        "md",
        "# 03 · Prototypes and planning (Hjelm et al. 2014, sec. IV-C, IV-D)\n\n"
        "The built-in prototype dictionary, and plans for store, pour and shake on the cleaning-spray "
        "cylinder: where they sit on the main axis, their f1, f2 and the importance sampler's ESS.",
    ),
    (
        "code",
        "import os\n"
        "import matplotlib\n"
        "matplotlib.use('Agg')\n"
        "import matplotlib.pyplot as plt\n"
        "import gxprob as gx\n"
        "from gxprob.models.prototypes import PrototypeDictionary\n"
        "SMALL = bool(os.environ.get('GXPROB_SMALL'))\n"
        "dictionary = PrototypeDictionary.builtin()\n"
        "print(dictionary)\n"
        "kb = gx.KnowledgeBase.open(':memory:')\n"
        "kb.load_pack('paper2014', scenario='fig5')\n"
        "obj = 'cleaning spray cylinder'\n"
        "plans = {}\n"
        "for task in ('store', 'pour', 'shake'):\n"
        "    plans[task] = kb.plan(obj, task, k=3, seed=0, proposals=512 if SMALL else 1024)\n"
        "    p = plans[task]\n"
        "    print(f'{task:6s} fraction {p.fractions[0]:.2f} (task mode within reach '\n"
        "          f'{kb.infer_fraction(obj, task):.2f})  f1 {p.f1[0]:.3g}  f2 {p.f2[0]:.3g}  ESS {p.ess:.1f}')",
    ),
    ("md", "## Where the plans sit on the object"),
    (
        "code",
        "view = kb.view(obj)\n"
        "fig, ax = plt.subplots(figsize=(4, 5))\n"
        "ax.scatter(view.points[:, 1], view.points[:, 2], s=1, c='0.7')\n"
        "for task, p in plans.items():\n"
        "    pos = p.poses[:, :3, 3]\n"
        "    ax.scatter(pos[:, 1], pos[:, 2], label=task)\n"
        "ax.set(xlabel='y (m)', ylabel='z (m)', aspect='equal')\n"
        "ax.legend()\n"
        "fig.savefig(os.devnull, format='png')",
    ),
    (
        "md",
        "## Importance sampling against the paper's Monte Carlo, at fixed time budgets\n\n"
        "What a user gets from each sampler within a budget: the top plan's success in PyBullet "
        "on the 108 simulated views of `bench_plan_real` (12 objects, 3 yaws, 3 tasks), each "
        "planned with `budget_ms` of 50 to 400 ms counted from before its set-up "
        "(`tests/benchmarks/bench_sampler_budget.py`, run by `make bench`, which writes "
        "`reports/sampler_budget.json`; without that file the figure shows the measurement "
        "shipped in `docs/figures/sampler_budget.json`). Bars: Wilson 95 % intervals.",
    ),
    (
        "code",
        "import json\n"
        "from pathlib import Path\n"
        "root = Path(gx.__file__).resolve().parent.parent\n"
        "src = root / 'reports' / 'sampler_budget.json'\n"
        "if not src.exists():\n"
        "    src = root / 'docs' / 'figures' / 'sampler_budget.json'\n"
        "curves = json.loads(src.read_text())\n"
        "fig, ax = plt.subplots(figsize=(5, 3.2))\n"
        "for sampler in ('importance', 'monte-carlo'):\n"
        "    rows = sorted((int(k.split('@')[1]), v) for k, v in curves['rows'].items()\n"
        "                  if k.split('@')[0] == sampler)\n"
        "    b = [r[0] for r in rows]\n"
        "    rate = [100 * r[1]['rate'] for r in rows]\n"
        "    err = [[100 * (r[1]['rate'] - r[1]['wilson'][0]) for r in rows],\n"
        "           [100 * (r[1]['wilson'][1] - r[1]['rate']) for r in rows]]\n"
        "    ax.errorbar(b, rate, yerr=err, marker='o', capsize=3, label=sampler)\n"
        '    print(sampler, [f"{x} ms: {r:.0f} %" for x, r in zip(b, rate, strict=True)])\n'
        "ax.set(xscale='log', xlabel='budget (ms)', ylabel='top-plan success (%)',\n"
        "       title=f\"{curves['queries']} views ({src.parent.name})\")\n"
        "ax.legend()\n"
        "fig.savefig(os.devnull, format='png')",
    ),
]

NB04 = [
    (
        "md",
        "# 04 · Decomposition by graspability (the graspability paper, Fig. 2 and 8, Table 2)\n\n"
        "Kinect views of a box from two pairs of opposite cameras (+-x and +-y, the rig the model "
        "was trained with; the paper used one pair), its supervoxels, contact pairs, grasp "
        "ellipses, regions and the gripper pose, with the model trained in simulation and shipped "
        "in kb/decomposition; then Table 2 on held-out objects.",
    ),
    (
        "code",
        "import math\n"
        "import os\n"
        "from pathlib import Path\n"
        "import matplotlib\n"
        "matplotlib.use('Agg')\n"
        "import gxprob as gx\n"
        "from gxprob.geometry.synthetic import Primitive, primitive_view\n"
        "from gxprob.decomposition.plot import plot_decomposition, plot_stages\n"
        "from gxprob.decomposition.campaign.objects import camera_azimuths\n"
        "SMALL = bool(os.environ.get('GXPROB_SMALL'))\n"
        "kb = gx.KnowledgeBase.open(':memory:')\n"
        "box = Primitive('box', (0.05, 0.07, 0.12))\n"
        "for azimuth in camera_azimuths():\n"
        "    kb.observe(primitive_view(box, elevation=math.radians(20), azimuth=azimuth, seed=1), 'box')\n"
        "result = kb.decompose('box')\n"
        "print(result.reason or f'{len(result.regions)} regions')\n"
        "for r in result.regions[:3]:\n"
        "    print(f'cluster {r.cluster}: p(g|c) = {r.probability:.2f}, grasp at {r.grasp.position.round(3)}')",
    ),
    (
        "code",
        "fig = plot_decomposition(result, title='Fig. 2: regions and the grasp')\n"
        "fig.savefig(os.devnull, format='png')\n"
        "fig = plot_stages(result)\n"
        "fig.savefig(os.devnull, format='png')",
    ),
    (
        "md",
        "## Table 2: planning, grasp-ellipse and overall success on novel objects\n\n"
        "The evaluation of `tests/decomposition/test_table2.py` "
        "(`gxprob.decomposition.campaign.evaluation.table2`): six primitives of sizes not in "
        "training and the eleven test YCB objects (from `../shared/datasets/ycb`, or `GXPROB_YCB`), "
        "upright at seeded yaws, seen by the training rig, decomposed, and the best region's grasp "
        "tried (lift and hold, 3 mm / 5 degrees execution noise). The paper's figures are from a "
        "real robot with two Kinects. The test suite's small mode evaluates three of the objects, "
        "each with its seed of the whole table.",
    ),
    (
        "code",
        "from gxprob.decomposition.campaign.evaluation import PAPER_TABLE2, RATES, holdout_objects, table2\n"
        "from gxprob.decomposition.model import DecompositionModel\n"
        "model = DecompositionModel.default()\n"
        "ycb = Path(os.environ.get('GXPROB_YCB') or Path(gx.__file__).resolve().parents[2] / 'shared' / 'datasets' / 'ycb')\n"
        "objects = holdout_objects(ycb if ycb.is_dir() else None)\n"
        "names = [o.name for o in objects]\n"
        "pick = [names.index(n) for n in ('test_box_0', 'YcbGelatinBox', 'YcbHammer') if n in names]\n"
        "table = table2(objects, model, seed=100, select=pick if SMALL else None)\n"
        "rates = table.rates()\n"
        "print(f'{len(table.rows)} novel objects, {table.camera_pairs} pairs of opposite cameras')\n"
        "print(f\"{'':8s} {'planning':>9s} {'ellipse':>9s} {'overall':>9s}\")\n"
        "print(f\"{'paper':8s} \" + ' '.join(f'{PAPER_TABLE2[k]:9.0%}' for k in RATES))\n"
        "print(f\"{'gxprob':8s} \" + ' '.join(f'{rates[k]:9.0%}' for k in RATES))",
    ),
    ("md", "### Per object"),
    (
        "code",
        "print(table.table())\n"
        "for r in table.failures:\n"
        "    print(f'{r.object}: failed at {r.stage}' + (f' ({r.reason})' if r.reason else ''))",
    ),
]


#: a cell id as nbformat 4.5 allows it: 1-64 characters of letters, digits, ``-`` and ``_``
CELL_ID = re.compile(r"[a-zA-Z0-9_-]{1,64}")


def cell_id(name: str, index: int) -> str:
    """The id of cell ``index`` of notebook ``name``: its stem and index, the same on every run
    (nbformat's default is random, so every regeneration would rewrite every notebook)."""
    found = f"{Path(name).stem}-{index:02d}"
    if not CELL_ID.fullmatch(found):
        raise ValueError(f"cell id {found!r} is not valid nbformat; rename the notebook {name!r}")
    return found


def write(name: str, cells: list[tuple[str, str]]) -> None:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    nb.cells = [
        (nbformat.v4.new_markdown_cell if kind == "md" else nbformat.v4.new_code_cell)(
            src, id=cell_id(name, i)
        )
        for i, (kind, src) in enumerate(cells)
    ]
    nbformat.validate(nb)
    nbformat.write(nb, HERE / name)


if __name__ == "__main__":
    HERE.mkdir(exist_ok=True)
    write("01_attributes_and_induction.ipynb", NB01)
    write("02_task_constraints.ipynb", NB02)
    write("03_prototypes_and_planning.ipynb", NB03)
    write("04_decomposition.ipynb", NB04)
    write("05_trials_and_robustness.ipynb", NB05)
