# A WamScenario (hsmm_drake.scenes.station.load_wam_scenario): the WAM on its table in the ready
# pose, held by a person for 1.1 s and pushed once. Keys left out keep their defaults.
plant_config:
  time_step: 0.002
  discrete_contact_approximation: lagged
model_file: package://hsmm_drake/scenes/wam_on_table.dmd.yaml
end_effector_frame: pusher::tip
initial_positions: [0.0, 0.6, 0.0, 1.6, 0.0, 0.9, 0.0]
control_period: 0.002
controller:
  virtual_mass: 3.0
  velocity_gain: 25.0
perturbations:
- {kind: hold, start: 1.0, duration: 1.1, stiffness: 5000.0, damping: 40.0}
- {kind: push, start: 3.0, duration: 0.5, direction: [0.0, 1.0, 0.0], magnitude: 30.0}
