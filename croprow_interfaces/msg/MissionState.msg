# The controller's whole-field mission (croprow_control/mission.py), published on /croprow/mission when
# it changes (latched) and once a second. NaN marks a distance that is not known.

string STATE_FOLLOW="FOLLOW"              # steering by the line
string STATE_END_APPROACH="END_APPROACH"  # the row end is near: driving the last metres on odometry
string STATE_AT_END="AT_END"              # at the row end
string STATE_TURN="TURN"                  # turning in the headland into the next row
string STATE_ENTER="ENTER"                # entering the new row
string STATE_DONE="DONE"                  # every row driven (zero velocity)

# stamp: the controller's clock when published
std_msgs/Header header

bool armed
string state             # one of STATE_*
string reason            # why the mission is in this state, for people
uint32 rows_done
uint32 turns
string at_row_end        # stop | turn_left | turn_right | serpentine
float64 along_row_m      # driven along the current row
float64 to_row_end_m     # from base_link to the row end
float64 row_spacing_m    # the spacing the turn uses (parameter or measured)
string stop_reason       # why the command is zero: a croprow_control StopReason name (LOST, STALE, ROW_END, …), "" while driving
