# The perturbation study the paper left for future work (Calinon et al. 2011, Sec. V):
# the S-shape experiment and all 30 LASA shapes, every weighting and the time-space knob at 11
# values, four perturbation types at 3 onsets x 3 durations, and the unperturbed baseline.
# 31 skills x 18 weightings x 37 perturbations x 1 seed = 20646 runs.
#
#   hsmm-drake study studies/perturbations.yaml --out outputs/perturbations     # Dask, one worker per core
#   hsmm-drake report outputs/perturbations
#
# Onsets and durations are fractions of the movement (T = 200 samples); the paper's hold is
# onset 0.47, duration 0.33 (iterations 95-160). Lengths are fractions of the span (the
# diagonal of the demonstrations' bounding box).
name: perturbations
skills:
- task: s_shape                 # the paper's experiment: K = 6, T = 200, via-point systems
- task: lasa
  shapes: all
  n_samples: 200
  n_states: 6
  stability: auto
weightings:
- time
- gmm
- hmm
- thmm
- hsmm
- thsmm
- {name: generalized, w1: 0.5, w2: 1.0}
- {name: timespace, grid: {time: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]}}
perturbations:
- {kind: none}
- kind: hold                    # a person holds the hand still
  onset: [0.25, 0.45, 0.65]
  duration: [0.1, 0.2, 0.33]
- kind: push                    # pushed sideways (to the left of the motion) by 10 % of the span
  direction: normal
  distance: 0.1
  force: 20.0                   # (on the WAM: newtons)
  onset: [0.25, 0.45, 0.65]
  duration: [0.1, 0.2, 0.33]
- kind: slow_down               # a person resisting: the velocity at a quarter
  factor: 0.25
  damping: 100.0                # (on the WAM: N s/m)
  onset: [0.25, 0.45, 0.65]
  duration: [0.1, 0.2, 0.33]
- kind: displacement            # moved back along the motion by 10 % of the span, then released
  direction: backward
  distance: 0.1
  onset: [0.25, 0.45, 0.65]
  duration: [0.1, 0.2, 0.33]
seeds: [0]
settings:
  horizon: 2.0                  # every run lasts two movements
  lag_window: 0.25
