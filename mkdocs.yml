site_name: blfquad
site_description: Barrier-Lyapunov-function controllers for quadrotors under state constraints
docs_dir: docs
strict: true
nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Your own mission file: missions.md
  - "Wind: Dryden turbulence": world.md
  - A payload on a cable: slung.md
  - Vehicles (Pelican, x450, Crazyflies): vehicles.md
  - Bounds that hold (design rule, engage, pre-flight check): design.md
  - Your own controller: controllers.md
  - Campaigns (local and Dask): campaigns.md
  - RotorPy: rotorpy.md
  - Fly it on a Crazyflie: crazyflie.md
  - The reproduction and what it found: reproduction.md
  - Background:
      - Architecture: architecture.md
      - Packed vectors (layouts): layouts.md
      - The robust law: robust_law.md
      - Chapter 3 findings: chapter3_findings.md
      - Chapter 4 on a real flight stack: chapter4_findings.md
      - Gaps in the proofs: proofs.md
      - Speed, pass by pass: speed.md
      - Compile time (cold start): compile_time.md
      - Batches and SIMD across vehicles: batch.md
  - The thesis's future work:
      - Time-varying (funnel) bounds: funnel.md
      - Actuator limits: actuator_limits.md
      - Unknown uncertainty bounds (adaptive rho): adaptive.md
      - The future work, compared: future_work.md
  - Examples (executed): examples/index.md
  - API reference:
      - Overview: reference/api.md
      - simulate: reference/simulate.md
      - QuadrotorPlant: reference/quadrotor.md
      - GeometricController: reference/geometric.md
      - MissionEnv: reference/mission_env.md
hooks:
  - docs/hooks/gallery.py
exclude_docs: |
  hooks/
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
