# The WAM bolted on a table, a pusher on its tool flange (hsmm_drake).
# World frame: on the floor below the centre of the table top, z up; the table surface is at
# z = 0.75 m and the WAM base at (-0.5, 0, 0.75), its shoulder 0.346 m higher.
directives:
- add_model:
    name: table
    file: package://hsmm_drake/table/table.urdf
- add_weld:
    parent: world
    child: table::table
- add_model:
    name: wam
    file: package://hsmm_drake/wam7/wam7.urdf
    default_joint_positions:
      wam_joint_1: [0.0]
      wam_joint_2: [0.6]
      wam_joint_3: [0.0]
      wam_joint_4: [1.6]
      wam_joint_5: [0.0]
      wam_joint_6: [0.9]
      wam_joint_7: [0.0]
- add_weld:
    parent: table::wam_mount
    child: wam::base_link
- add_model:
    name: pusher
    file: package://hsmm_drake/wam7/pusher.urdf
- add_weld:
    parent: wam::tool_plate
    child: pusher::pusher
# The pusher rod starts inside the wrist envelope: ignore pusher-wrist contacts.
- add_collision_filter_group:
    name: wrist_and_tool
    members: [wam::wrist_yaw_link, wam::wrist_pitch_link, wam::wrist_palm_link, pusher::pusher]
    ignored_collision_filter_groups: [wrist_and_tool]
