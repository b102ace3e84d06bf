# About ten runs of the point experiment: for the tests and for a first look (seconds).
#   hsmm-drake study studies/smoke.yaml --out outputs/smoke --engine serial
name: smoke
skills:
- task: lasa
  shapes: [Sshape]
  n_samples: 100          # half the usual T: a fast fit
  n_states: 5
  stability: via_points   # one formulation (auto fits two)
weightings:
- gmm
- thsmm
- {name: timespace, time: 0.5}
perturbations:
- {kind: none}
- {kind: hold, onset: 0.47, duration: 0.33}
- {kind: push, onset: 0.4, duration: 0.05, direction: normal, distance: 0.15}
- {kind: displacement, onset: 0.4, duration: 0.05, direction: backward, distance: 0.1}
seeds: [0]
