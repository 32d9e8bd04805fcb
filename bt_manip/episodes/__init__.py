"""One episode and many: running a level's tree, evaluation, limits check, plots and videos."""
