"""The paper's experiments, run in process on the batched simulator (no rclpy).

    scenario               scenario files (config/scenarios/*.yaml)
    case1                  ``pifdi-case1``: Case 1 (table, JSON, figures)
    case1_metrics          Case 1 metrics and results table from recorded time series
    montecarlo/            Case 2: ``pifdi-montecarlo`` (trial drawing, runner, metrics, tables)
    threshold_calibration  ``pifdi-calibrate``: the detector threshold from fault-free runs
    figures                PNG figures of Case 1 and the Monte Carlo
    report                 ``pifdi-report``: Case 1 and Case 2 in one Markdown report
"""
