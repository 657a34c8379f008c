"""The analytic checks: thresholds derived from the shared contact model, before any engine runs,
that judge each engine on its own (docs/analytic-checks.md).

- `thresholds`: the slip, squeeze-out (on the table and lifted), twist-out, pivot and walk thresholds, computed;
- `trials`: each check as a trial an engine runs, and the verdict over its trials;
- `cli`: `python -m benchmarks.analytic_checks`, the checks in every engine, with a results page
  and a recording (`recording`).
"""
