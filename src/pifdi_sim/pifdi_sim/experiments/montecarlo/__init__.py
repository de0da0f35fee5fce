"""The Monte Carlo of the paper (Case 2): ``pifdi-montecarlo``.

    draw     McScenario (the scenario file) and make_trials: one random stream per trial
    runner   run_summary (a batch of trials through plant + PI-FDI), run_trials (fixed-size
             chunks over a worker pool), run_batches (several batches on one pool, side by
             side), run_case2 (the faulty and fault-free trials)
    metrics  mc_metrics, closed_loop_metrics
    tables   metrics_table, table2, write_csv
    cli      the command: build_parser, main
"""
