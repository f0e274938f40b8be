"""The paper's evaluation as `lhd bench EXPERIMENT`: cases (experiments), methods (every one a
Planner, judged by validate_plan), a resumable runner with crash and timeout rows, reports in the
paper's layout and the merge of shards. Commands and protocol: docs/bench.md."""
