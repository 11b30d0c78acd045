site_name: vbijax
site_description: Differentiable vehicle–bridge interaction simulation on JAX
repo_url: ""
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
nav:
  - Home: index.md
  - Simulations and sweeps: usage.md
  - Damage identification: identification.md
  - 3D decks: decks.md
  - Theory: theory.md
  - Verification: verification.md
  - Performance: performance.md
  - Command line: cli.md
  - Scenario files: scenario-files.md
  - Notebooks:
      - Quarter-car verification: notebooks/01_quarter_car_verification.ipynb
      - Half car on a class A road: notebooks/02_half_car_class_a.ipynb
      - A damage sweep: notebooks/03_damage_sweep.ipynb
      - Damage identification: notebooks/04_damage_identification.ipynb
      - A 3D deck: notebooks/05_3d_deck.ipynb
  - API reference:
      - vbijax: api/vbijax.md
      - inverse: api/inverse.md
  - Dependencies: dependencies.md
  - Changelog: changelog.md
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: false
            heading_level: 2
            merge_init_into_class: true
            # Signatures and fields with their jaxtyping shapes (Float[Array, "n_t n_axles"]); fields
            # without a docstring of their own are listed too, so the shapes of every field show.
            show_signature_annotations: true
            separate_signature: true
            show_if_no_docstring: true
            filters: ["!^_[^_]", "!^__(all|version|post_init)__$"]
