"""Analysis of nHH designs: vectorised physical performance, exact force capability, verified
worst cases and multi-objective synthesis (issue 17). Import the sub-modules directly."""
