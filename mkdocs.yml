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
      - Gripper constraints and the planner: concepts/planning.md
      - Decomposition by graspability: concepts/decomposition.md
      - The learning loop: concepts/learning.md
      - Evaluation at scale: concepts/evaluation.md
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
plugins:
  - search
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
