# The three big push buttons of the melody task (paper, section IV), welded on the table top.
# Load after wam_on_table.dmd.yaml (they are welded to table::table, whose frame is on the floor
# below the centre of the top; the top surface is at z = 0.75 m).
#
# A row across the table in front of the WAM (base at (-0.5, 0, 0.75), shoulder 0.346 m higher),
# 0.25 m apart, cap tops at z = 0.83 m (0.08 m above the table):
#   button_white  housing at (0.10, -0.25, 0.75), cap_top at (0.10, -0.25, 0.83)
#   button_red    housing at (0.10,  0.00, 0.75), cap_top at (0.10,  0.00, 0.83)
#   button_blue   housing at (0.10,  0.25, 0.75), cap_top at (0.10,  0.25, 0.83)
# Cap tops are 0.66-0.70 m from the shoulder. The joints are button_<colour>::press.
directives:
- add_model:
    name: button_white
    file: package://hsmm_drake/buttons/button_white.sdf
- add_weld:
    parent: table::table
    child: button_white::housing
    X_PC:
      translation: [0.10, -0.25, 0.75]
- add_model:
    name: button_red
    file: package://hsmm_drake/buttons/button_red.sdf
- add_weld:
    parent: table::table
    child: button_red::housing
    X_PC:
      translation: [0.10, 0.0, 0.75]
- add_model:
    name: button_blue
    file: package://hsmm_drake/buttons/button_blue.sdf
- add_weld:
    parent: table::table
    child: button_blue::housing
    X_PC:
      translation: [0.10, 0.25, 0.75]
