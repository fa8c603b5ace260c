format: gxprob-pack/2
name: paper2014
description: The objects, tasks and demonstrations of Hjelm, Detry, Ek and Kragic, 'Representations for
  cross-task, cross-object grasp transfer', ICRA 2014 (Fig. 2-6). Views are simulated Kinect captures
  of primitives whose dimensions reproduce Fig. 3; made by scripts/make_paper2014_pack.py.
objects:
- name: mashed potato cuboid
  views:
  - views/mashed_potato_cuboid.npz
  shape:
    kind: box
    size:
    - 0.05401
    - 0.14778
    - 0.19026
  info:
    capture:
      distance: 0.8
      elevation_deg: 25.0
      azimuth_deg: 10.0
      grazing_start_deg: 60.0
      grazing_full_deg: 80.0
      seed: 2014
    paper_fig3:
      elongation:
      - 0.76
      - 0.28
      size: 2.76
    measured:
      elongation:
      - 0.7626
      - 0.2866
      size: 2.7476
- name: cleaning spray cylinder
  views:
  - views/cleaning_spray_cylinder.npz
  shape:
    kind: cylinder
    radius: 0.03573
    height: 0.19451
  info:
    capture:
      distance: 0.8
      elevation_deg: 0.0
      azimuth_deg: 0.0
      grazing_start_deg: 68.1
      grazing_full_deg: 88.1
      seed: 2014
    paper_fig3:
      elongation:
      - 0.34
      - 0.19
      size: 2.75
    measured:
      elongation:
      - 0.3518
      - 0.1852
      size: 2.7667
- name: salt cylinder
  views:
  - views/salt_cylinder.npz
  shape:
    kind: cylinder
    radius: 0.03956
    height: 0.14346
  info:
    capture:
      distance: 0.8
      elevation_deg: 0.0
      azimuth_deg: 0.0
      grazing_start_deg: 43.0
      grazing_full_deg: 63.0
      seed: 2014
    paper_fig3:
      elongation:
      - 0.46
      - 0.16
      size: 2.02
    measured:
      elongation:
      - 0.4663
      - 0.1634
      size: 2.0327
- name: salt cuboid
  views:
  - views/salt_cuboid.npz
  shape:
    kind: box
    size:
    - 0.03357
    - 0.07343
    - 0.134
  info:
    capture:
      distance: 0.8
      elevation_deg: 25.0
      azimuth_deg: 10.0
      grazing_start_deg: 60.0
      grazing_full_deg: 80.0
      seed: 2014
    paper_fig3:
      elongation:
      - 0.54
      - 0.26
      size: 1.93
    measured:
      elongation:
      - 0.5403
      - 0.2576
      size: 1.9292
scenarios:
  fig4:
    demonstrations:
    - task: pour
      object: cleaning spray cylinder
      fraction: 0.81
    - task: pour
      object: salt cuboid
      fraction: 0.69
    - task: pour
      object: mashed potato cuboid
      afforded: false
  fig5:
    demonstrations:
    - task: store
      object: mashed potato cuboid
      fraction: 0.21
    - task: store
      object: cleaning spray cylinder
      fraction: 0.2
    - task: store
      object: salt cylinder
      fraction: 0.29
    - task: store
      object: salt cuboid
      fraction: 0.28
    - task: pour
      object: mashed potato cuboid
      fraction: 0.8
    - task: pour
      object: cleaning spray cylinder
      fraction: 0.81
    - task: pour
      object: salt cylinder
      fraction: 0.66
    - task: pour
      object: salt cuboid
      fraction: 0.69
    - task: shake
      object: mashed potato cuboid
      fraction: 0.51
    - task: shake
      object: cleaning spray cylinder
      fraction: 0.44
    - task: shake
      object: salt cylinder
      fraction: 0.46
    - task: shake
      object: salt cuboid
      fraction: 0.45
  fig6:
    demonstrations:
    - task: store
      object: mashed potato cuboid
      fraction: 0.21
    - task: pour
      object: mashed potato cuboid
      afforded: false
    - task: pour
      object: cleaning spray cylinder
      fraction: 0.64
    - task: shake
      object: salt cylinder
      fraction: 0.46
default_scenario: fig6
