site_name: gxprob
site_description: A probabilistic knowledge base for task-oriented grasp transfer
repo_url: ""
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Tutorial: tutorial.md
  - Concepts:
      - Object frame and attributes: concepts/attributes.md
      - Affordance induction: concepts/induction.md
      - Task constraints: concepts/task-constraints.md
      - The knowledge base: concepts/knowledge-base.md
      - Files, opening and durability: concepts/files.md
      - Grasp trials in simulation: concepts/simulation.md
      - Your own gripper: concepts/gripper.md
      - Gripper constraints and the planner: concepts/planning.md
      - Decomposition by graspability: concepts/decomposition.md
      - The learning loop: concepts/learning.md
      - Evaluation at scale: concepts/evaluation.md
      - Real sensors and robots: concepts/real-sensors.md
      - Seeing what it computes: concepts/visualisation.md
      - The service (gxprob serve): concepts/service.md
      - The teaching studio: concepts/studio.md
  - Notebooks:
      - 01 Attributes and induction: notebooks/01_attributes_and_induction.ipynb
      - 02 Task constraints: notebooks/02_task_constraints.ipynb
      - 03 Prototypes and planning: notebooks/03_prototypes_and_planning.ipynb
      - 04 Decomposition: notebooks/04_decomposition.ipynb
      - 05 Trials and robustness: notebooks/05_trials_and_robustness.ipynb
      - 06 Practice: notebooks/06_practice.ipynb
      - 07 Active learning: notebooks/07_active_learning.ipynb
  - Command-line reference: cli.md
  - Results at scale: results.md
  - Architecture: architecture.md
  - References: references.md
  - API reference:
      - Knowledge base: api/knowledge.md
      - Geometry: api/geometry.md
      - Attributes: api/attributes.md
      - Models: api/models.md
      - Distributions: api/distributions.md
      - Simulation: api/sim.md
      - Planning: api/planning.md
      - Decomposition: api/decomposition.md
      - Evaluation: api/evaluation.md
      - Visualisation: api/viz.md
      - Service: api/service.md
      - Teaching studio: api/studio.md
      - Grippers: api/hand.md
      - Errors and constants: api/errors.md
      - Command line: api/cli.md
  - Contributing: contributing.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
extra_javascript:
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js
hooks:
  - scripts/mkdocs_plotly_hook.py  # plotly.js for the notebooks' figures, from the site itself
plugins:
  - search
  - mkdocs-jupyter:
      execute: false  # docs/notebooks/ holds executed copies (scripts/render_notebooks.py)
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
