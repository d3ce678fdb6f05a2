"""The reproduction report (`hybridhrl reproduce`): the plan of runs, statistics over seeds,
the paper's tables with ours beside them, and the figures. Above train and evaluate."""
