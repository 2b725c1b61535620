"""The results layer: result folders on disk (time series, metrics, metadata), the metrics of a
run, the paper's target values and the comparison report. Reads and writes files and arrays;
knows nothing of FMUs, PyBullet or scenario files."""
