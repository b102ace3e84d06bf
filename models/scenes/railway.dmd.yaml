# The model railway of the second WAM task (hsmm_drake): track + train (model "railway") welded
# on the table top, in front of the WAM. Process after wam_on_table.dmd.yaml (it needs the
# table), e.g. as WamScenario.directives (hsmm_drake.railway.railway_directives()).
# The track frame (origin at the start of the centreline, on the table surface) sits at world
# (-0.03, -0.33, 0.75): the layout spans x in [-0.03, 0.18], y in [-0.33, 0.33]; the bridge
# crosses y = 0 at x = 0.18. Keep in step with hsmm_drake.railway.DEFAULT_PLACEMENT.
directives:
- add_model:
    name: railway
    file: package://hsmm_drake/railway/track.urdf
    default_joint_positions:
      track_joint: [0.0]
      car_lift: [0.0]
- add_weld:
    parent: table::table
    child: railway::track
    X_PC:
      translation: [-0.03, -0.33, 0.75]
