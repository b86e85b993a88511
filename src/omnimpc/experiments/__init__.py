"""The paper's experiments, one module per figure; each ``run(out_dir)`` returns metrics."""
