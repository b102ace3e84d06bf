# The perturbation study on the WAM in Drake: the melody (buttons) and the railway (a train in the
# hand), four perturbation types at three onsets, the paper's corners (GMM, HSMM, tHSMM) and the
# time-space knob between them. 2 skills x 6 weightings x 13 perturbations = 156 runs (each a
# 13-16 s simulated reproduction, 1.5-3 s of computing on an idle core).
#
#   hsmm-drake study studies/robot.yaml --out outputs/robot && hsmm-drake report outputs/robot
#
# Onsets and durations are fractions of the demonstrated task (melody 11.9 s, railway 9.1 s):
# a hold of 0.1 is 1.2 s of the melody, the paper's 1.1 +- 0.1 s. Forces in N, drag in N s/m,
# the displacement in fractions of the span of the demonstrations (about 0.5 m).
name: robot
skills:
- task: melody                  # MelodyConfig defaults: K = 11, 2 demonstrations, eps = 3/s
- task: railway                 # RailwayConfig defaults: K = 8, 2 demonstrations
weightings:
- gmm
- hsmm
- thsmm
- {name: timespace, grid: {time: [0.25, 0.5, 0.75]}}
perturbations:
- {kind: none}
- {kind: hold, onset: [0.3, 0.45, 0.6], duration: 0.1}
- {kind: push, direction: normal, force: 10.0, onset: [0.3, 0.45, 0.6], duration: 0.03}
- {kind: slow_down, damping: 100.0, onset: [0.3, 0.45, 0.6], duration: 0.1}
- {kind: displacement, direction: backward, distance: 0.1, onset: [0.3, 0.45, 0.6], duration: 0.05}
seeds: [0]
settings:
  lag_window: 0.25
