# @package controller
# Our cost (the default): the paper's terms (eq. 4-5) plus every extra term and the
# acceleration limits; the values equal the schema defaults (jaxwheel/control/config.py,
# CostTermsConfig). controller/cost=paper keeps the paper's terms only.
cost:
  terms:
    via_heading: true
    heading: true
    effort_w: true
    rate_v: true
    rate_w: true
    terminal: true
    terminal_heading: true
    obstacle: true
    moving_obstacle: true
