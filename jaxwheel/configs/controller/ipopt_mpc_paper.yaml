# ipopt_mpc with the paper's cost only (controller/cost=paper), as one name for paper_tables.py
# (controllers=[slerp_mpc,ipopt_mpc,ipopt_mpc_paper,teb]) and aggregate.py.
defaults:
  - ipopt_mpc
  - override cost: paper
  - _self_
