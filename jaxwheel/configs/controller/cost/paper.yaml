# @package controller
# The paper's cost only (eq. 4-5): lambda (J1 + J2 tracking), beta (J3 v^2 effort), gamma
# (J4 + J5 via points), the local-map window x/y bounds (eq. 5, a penalty: state_bounds) and
# the input bounds (the robot's v/w limits); no acceleration limits. Switch one of our terms back
# on with controller.cost.terms.<term>=true (e.g. obstacle) or controller.use_accel_limits=true.
use_accel_limits: false
cost:
  terms:
    via_heading: false
    heading: false
    effort_w: false
    rate_v: false
    rate_w: false
    terminal: false
    terminal_heading: false
    obstacle: false
    moving_obstacle: false
