"""Maintainer tools: checks and measurements for reviewing a change. Each runs as
``python -m freepistonstart.maintainer.<name>`` (``--help`` for its usage):

* compare_evaluate_rows: two evaluate.py --json records, row by row;
* mean_scores, paired_scores: the mean score beside the IQM; each row against a reference
  row on the same episodes (freepistonstart.benchmark.paired_difference);
* validation_seeds: a learned starter against energy shaping on the validation seeds;
* trajectory_fingerprint, starter_code_change: did a change move a trajectory, or a starter's
  action, against another revision?
* step_cost, step_shares, starter_cost, evaluate_trace: where the time goes;
* resolve_unchanged: does a fresh oracle search still return the shipped entries?

The modules they share: command_line (parser, one-line errors), evaluate_records (reading
records), revision (another revision's code in a temporary git worktree, run in a process of its
own) and starter_side (the starter measurements both codes run).
"""
